"""identification: how models come from data (modal tests, static tests, recordings)."""

import rom as _rom  # noqa: F401  (x64 and host devices first)
