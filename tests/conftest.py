import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
# One persistent XLA compilation cache for the test run, its xdist workers and the notebook kernels they
# start (they inherit the environment): many tests compile the same programs.  It lives in the checkout
# (ignored by git), so a fresh clone starts cold.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax-cache"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
# Most of the suite's time is XLA compiling programs that then run for milliseconds.  XLA:CPU's older
# (non-"fusion emitter") code generator compiles them about a quarter faster; what is computed is the same
# HLO.  Measured on 2 cores, cold cache: 652 s -> 579 s for the whole suite.  A user's own choice wins.
if "xla_cpu_use_fusion_emitters" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_use_fusion_emitters=false").strip()

# The engine's shape annotations are checked while the tests run (jaxtyping + beartype at every call of an
# annotated function or Module constructor in ``integrators``); installed before anything imports it.
from jaxtyping import install_import_hook  # noqa: E402

with install_import_hook("integrators", "beartype.beartype"):
    import integrators  # noqa: E402, F401

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import rom  # noqa: E402

# float64 and one CPU device per core (at most 8; ROM_HOST_DEVICES=N chooses), before any test builds arrays.
rom.configure()


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def pytest_collection_modifyitems(config, items):
    """Under ``pytest -n`` (``--dist loadgroup``, pyproject.toml), the tests of a module that share a module-scoped
    fixture run on one worker: its setup (often a compile of tens of seconds) is computed once, not once per
    worker that happens to receive one of them.  The other tests are handed out one by one as before."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        if any(defs[-1].scope == "module" for defs in info.name2fixturedefs.values() if defs):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
