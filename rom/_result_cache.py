"""A content-addressed cache of pure, expensive results, as JSON files (never pickles).

A result is stored under the SHA-256 of everything it depends on: the caller's inputs (JSON), the source
and data files of the ``rom``, ``identification`` and ``integrators`` packages, and the versions of
Python, JAX, jaxlib and NumPy with JAX's float64 switch.  Any change to any of these gives another key, so
a stored result is only ever returned for the very computation that produced it.  Each file also keeps
its inputs, which are compared on reading; a file that cannot be read is recomputed and replaced.

Where: ``$ROM_CACHE_DIR/results`` if that is set, else ``$XDG_CACHE_HOME/modal-rom/results``
(``~/.cache/modal-rom/results``).  ``ROM_NO_CACHE=1`` (or ``cache=False``, the command line's
``--no-cache``) computes afresh and stores nothing.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable

from integrators._config import cache_disabled, user_cache_home

from ._files import atomic_write_text

FORMAT = "result-cache/1"
_PACKAGES = ("rom", "identification", "integrators")


def result_cache_dir() -> Path:
    raw = os.environ.get("ROM_CACHE_DIR")
    return Path(raw).expanduser() / "results" if raw else user_cache_home() / "results"


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 of every ``.py`` and ``.json`` file of the three packages (path and content) and the versions
    that can change a number."""
    from importlib.metadata import version

    import jax

    digest = hashlib.sha256()
    root = Path(__file__).resolve().parents[1]
    for package in _PACKAGES:
        folder = root / package
        files = sorted(p for p in folder.rglob("*") if p.suffix in (".py", ".json") and p.is_file())
        for path in files:
            digest.update(str(path.relative_to(root)).encode())
            digest.update(hashlib.sha256(path.read_bytes()).digest())
    versions = (platform.python_version(), *(version(p) for p in ("jax", "jaxlib", "numpy")),
                bool(jax.config.read("jax_enable_x64")))
    digest.update(repr(versions).encode())
    return digest.hexdigest()


def cache_key(kind: str, inputs: dict) -> str:
    text = json.dumps({"kind": kind, "inputs": inputs}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256((code_fingerprint() + text).encode()).hexdigest()


def load_or_compute(kind: str, inputs: dict, compute: Callable[[], Any], *, encode: Callable[[Any], dict],
                    decode: Callable[[dict], Any], cache: bool = True) -> tuple[Any, str | None]:
    """``(result, key)``: the stored result of ``compute()`` for ``inputs`` if there is one, else computed
    (and stored).  ``key`` is the cache key of a result that was READ from the cache, ``None`` when it was
    computed here.  ``encode``/``decode`` map the result to and from a JSON-able dict."""
    if not cache or cache_disabled():
        return compute(), None
    key = cache_key(kind, inputs)
    path = result_cache_dir() / kind / f"{key}.json"
    try:
        stored = json.loads(path.read_text())
        if stored.get("format") == FORMAT and stored.get("key") == key and stored.get("inputs") == json.loads(
                json.dumps(inputs)):
            return decode(stored["result"]), key
    except (OSError, ValueError, KeyError, TypeError):
        pass  # absent or unreadable: computed again below and replaced
    result = compute()
    entry = {"format": FORMAT, "kind": kind, "key": key, "inputs": inputs, "result": encode(result)}
    try:
        atomic_write_text(path, json.dumps(entry) + "\n", overwrite=True)
    except OSError:
        pass  # a read-only or full cache folder costs the next run time, not this run's result
    return result, None
