"""Shared helpers for the benchmark scripts: timing, machine facts, result files."""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def machine() -> dict:
    import jax

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jax_devices": [str(d) for d in jax.devices()],
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
    }


def best_time(fn, repeats: int = 3) -> float:
    """Best wall time of ``fn()`` over repeats (fn must block until done)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def best_times_interleaved(fns, repeats: int = 3) -> list:
    """Best wall time of each ``fn()``, the functions taking turns in every round.

    On a shared (virtual) machine the speed drifts by 10-30 % between minutes; a ratio of two
    timings is only meaningful when both saw the same conditions, so they alternate.
    """
    best = [float("inf")] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


def write_results(name: str, payload: dict, quick: bool = False) -> Path:
    """Write ``results/NAME.json`` (``NAME_quick.json`` for a ``--quick`` run, so the full run's file stays)."""
    from rom._files import atomic_write_text

    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / (f"{name}_quick.json" if quick else f"{name}.json")
    atomic_write_text(path, json.dumps(payload, indent=2, default=float) + "\n", overwrite=True)
    return path


def print_table(rows: list[dict], columns: list[str]) -> None:
    widths = {c: max(len(c), *(len(_fmt(r.get(c))) for r in rows)) for c in columns}
    print("  ".join(c.ljust(widths[c]) for c in columns))
    for r in rows:
        print("  ".join(_fmt(r.get(c)).ljust(widths[c]) for c in columns))


def _fmt(x) -> str:
    if isinstance(x, float):
        return f"{x:.4g}"
    return "" if x is None else str(x)


def quick_vs_full(name: str, ratios: dict, how: str) -> dict:
    """How a ``--quick`` run's ratios relate to the full run's (``results/NAME.json``, if there is one).

    ``how`` says what the quick run leaves out.  Returns {"how", "full_run_file", "ratios": {peer:
    {"quick", "full", "quick_over_full"}}} (full None without a full run) and prints it as a table.
    """
    path = RESULTS / f"{name}.json"
    full = {}
    if path.exists():
        try:
            full = json.loads(path.read_text()).get("ratios", {}) or {}
        except (OSError, ValueError):
            full = {}
    rows, out = [], {}
    for peer, quick in ratios.items():
        f = full.get(peer)
        rel = quick / f if isinstance(f, (int, float)) and f and quick is not None else None
        out[peer] = {"quick": quick, "full": f, "quick_over_full": rel}
        rows.append({"peer": peer, "quick ratio": quick, "full-run ratio": f, "quick / full": rel})
    print(f"\nquick run ({how}) against the full run's {path.name if full else '(no full run on record)'}:")
    print_table(rows, ["peer", "quick ratio", "full-run ratio", "quick / full"])
    return {"how": how, "full_run_file": str(path.relative_to(RESULTS.parent.parent)) if full else None,
            "ratios": out}
