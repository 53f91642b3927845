"""The published numbers of both seed papers, shipped inside the package.

``seed_data("landing_gear")`` / ``seed_data("composite_wing")`` return the
machine-readable tables (copies of ``shared/data``): measured values as printed
in the papers, each block with a note on its source and on what is missing.
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources

_NAMES = ("landing_gear", "composite_wing")


@lru_cache(maxsize=None)
def _load(name: str) -> str:
    return resources.files("rom.data").joinpath(f"{name}.json").read_text()


def seed_data(name: str) -> dict:
    if name not in _NAMES:
        raise ValueError(f"name must be one of {_NAMES}, got {name!r}")
    return json.loads(_load(name))
