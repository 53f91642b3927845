"""Compile and run time per stage (``python -m rom reproduce --profile``).

JAX reports every trace to a jaxpr, lowering to MLIR and backend compilation (or load from the
persistent compilation cache) as a time span through ``jax.monitoring``
(``/jax/core/compile/jaxpr_trace_duration``, ``.../jaxpr_to_mlir_module_duration``,
``.../backend_compile_duration``).  Spans nest (a jit traced inside another one's trace), so each
kind is the length of the *union* of its spans, and ``compile_seconds`` the union of all three:
wall time spent getting programs ready.  ``run_seconds`` is the rest of the stage's wall time
(execution, Python, I/O).
"""

from __future__ import annotations

import time

import jax

_KINDS = {
    "/jax/core/compile/jaxpr_trace_duration": "trace",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
    "/jax/core/compile/backend_compile_duration": "backend_compile",
}


def _union_length(spans) -> float:
    total, end = 0.0, -float("inf")
    for a, b in sorted(spans):
        if b <= end:
            continue
        total += b - max(a, end)
        end = b
    return total


class CompileProfile:
    """Collects JAX's compile-time spans while active; :meth:`since` summarises those after a mark."""

    def __init__(self):
        self.spans: list = []   # (kind, start, end), time.time() seconds

    def _on_span(self, event: str, start_time: float, end_time: float, **_):
        kind = _KINDS.get(event)
        if kind is not None:
            self.spans.append((kind, start_time, end_time))

    def start(self) -> "CompileProfile":
        jax.monitoring.register_event_time_span_listener(self._on_span)
        return self

    def stop(self) -> None:
        jax.monitoring.unregister_event_time_span_listener(self._on_span)

    @staticmethod
    def mark() -> float:
        return time.time()

    def since(self, mark: float, seconds: float) -> dict:
        """``{"seconds", "compile_seconds", "run_seconds", "trace_seconds", "lower_seconds",
        "backend_compile_seconds", "backend_compiles"}`` of the spans that started after ``mark``;
        ``seconds`` is the stage's measured wall time."""
        mine = [s for s in self.spans if s[1] >= mark]
        out = {"seconds": round(seconds, 2), "compile_seconds": round(_union_length([s[1:] for s in mine]), 2)}
        out["run_seconds"] = round(max(seconds - out["compile_seconds"], 0.0), 2)
        for kind in _KINDS.values():
            out[f"{kind}_seconds"] = round(_union_length([s[1:] for s in mine if s[0] == kind]), 2)
        out["backend_compiles"] = sum(1 for s in mine if s[0] == "backend_compile")
        return out


def print_profile(profile: dict, beside: tuple = ()) -> None:
    """A table of the per-stage profile (and the total); ``beside``: the stages that ran in a second process."""
    cols = ["seconds", "compile_seconds", "run_seconds", "trace_seconds", "lower_seconds", "backend_compile_seconds",
            "backend_compiles"]
    heads = ["stage", "total s", "compile s", "run s", "trace s", "lower s", "backend s", "compiles"]
    rows = [[name] + [row[c] for c in cols] for name, row in profile.items()]
    rows = [[f"{r[0]} (beside)" if r[0] in beside else r[0], *r[1:]] for r in rows]
    rows.append(["all"] + [round(sum(r[i] for r in rows), 2) for i in range(1, len(cols) + 1)])
    widths = [max(len(str(x)) for x in col) for col in zip(heads, *rows)]
    print("\nprofile (compile = trace + lower + backend compile or cache load, overlaps counted once):")
    for r in [heads] + rows:
        print("  ".join(str(x).rjust(w) if i else str(x).ljust(w) for i, (x, w) in enumerate(zip(r, widths))))
    if beside:
        print(f"({', '.join(beside)}: run in a second process at the same time as the others; 'all' adds up the "
              "stages, so it is more than the run's wall time)")
