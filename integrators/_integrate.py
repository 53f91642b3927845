"""Fixed-step integration of a modal term with ``lax.scan``, jit/vmap/grad-ready."""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._progress import progress_callback
from ._results import RESULTS
from ._solution import Solution
from ._solver import AbstractModalSolver, CacciolaMuscolino
from ._term import AbstractModalTerm


def _concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _check_inputs(term, q0, v0, loads, dt_save, substeps):
    if not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    if _concrete(dt_save) and not (np.asarray(dt_save) > 0):
        raise ValueError(f"dt_save must be > 0 (seconds), got {dt_save!r}")
    n_modes = term.omega.shape[-1]
    if q0.shape != (n_modes,) or v0.shape != (n_modes,):
        raise ValueError(
            f"q0 and v0 must have shape ({n_modes},) (one entry per mode), got {q0.shape} and {v0.shape}"
        )
    if loads.ndim != 2 or loads.shape[1] != n_modes or loads.shape[0] < 2:
        raise ValueError(
            f"loads must have shape (n_samples >= 2, {n_modes}) (modal load per sample), got {loads.shape}"
        )
    for name, arr in (("loads", loads), ("q0", q0), ("v0", v0)):
        if _concrete(arr) and not bool(jnp.all(jnp.isfinite(arr))):
            raise ValueError(f"{name} contains NaN or inf")


def integrate(
    term: AbstractModalTerm,
    solver: AbstractModalSolver | None = None,
    *,
    loads,
    dt_save,
    q0=None,
    v0=None,
    substeps: int = 1,
    t0=0.0,
    args: Any = None,
    checkpoint: bool = True,
    throw: bool = True,
    progress: bool = False,
) -> Solution:
    """Integrate q'' + 2 zeta omega q' + omega^2 q = p(t) + term.force(t, q, args).

    ``loads`` holds the modal load p at the save times t0 + k dt_save
    (k = 0..T-1), linear in between; each save interval is split into
    ``substeps`` steps of dt = dt_save / substeps.  Returns q, v at the save
    times and per-interval solver diagnostics.  With ``throw=True`` a failed
    solve raises (also under jit); with ``throw=False`` it is reported in
    ``Solution.result`` / ``first_failure`` and the state is left as computed.
    ``checkpoint`` rematerialises each step in reverse mode (saving only the
    Newton solutions) so memory does not grow with the Newton iterations.
    """
    solver = CacciolaMuscolino() if solver is None else solver
    loads = jnp.asarray(loads)
    dtype = jnp.result_type(term.omega.dtype, loads.dtype)
    n_modes = term.omega.shape[-1]
    q0 = jnp.zeros(n_modes, dtype) if q0 is None else jnp.asarray(q0, dtype)
    v0 = jnp.zeros(n_modes, dtype) if v0 is None else jnp.asarray(v0, dtype)
    loads = loads.astype(dtype)
    _check_inputs(term, q0, v0, loads, dt_save, substeps)
    dt = jnp.asarray(dt_save, dtype) / substeps
    t0 = jnp.asarray(t0, dtype)
    coeffs = solver.init(term, dt)
    n_intervals = loads.shape[0] - 1

    def substep(carry, i, p_start, p_end, t_start):
        q, v = carry
        frac0 = (i / substeps).astype(dtype)
        frac1 = ((i + 1) / substeps).astype(dtype)
        pa = p_start + frac0 * (p_end - p_start)
        pb = p_start + frac1 * (p_end - p_start)
        q1, v1, stats = solver.step(term, coeffs, t_start + i.astype(dtype) * dt, dt, q, v, pa, pb, args)
        return (q1, v1), stats

    if checkpoint:
        policy = jax.checkpoint_policies.save_only_these_names("newton_solution")
        substep = jax.checkpoint(substep, policy=policy, static_argnums=())

    def interval(carry, xs):
        k, p_start, p_end = xs
        t_start = t0 + k.astype(dtype) * dt_save_arr
        carry, stats = jax.lax.scan(
            lambda c, i: substep(c, i, p_start, p_end, t_start), carry, jnp.arange(substeps)
        )
        if progress:
            progress_callback(k, n_intervals)
        q, v = carry
        ok = jnp.all(stats.converged)
        finite = jnp.all(jnp.isfinite(q)) & jnp.all(jnp.isfinite(v))
        out = (q, v, jnp.max(stats.iterations), ok, jnp.max(stats.residual), finite)
        return carry, out

    dt_save_arr = jnp.asarray(dt_save, dtype)
    ks = jnp.arange(n_intervals)
    _, (qs, vs, its, conv, res, finite) = jax.lax.scan(
        interval, (q0, v0), (ks, loads[:-1], loads[1:])
    )
    qs = jnp.concatenate([q0[None], qs])
    vs = jnp.concatenate([v0[None], vs])
    its = jnp.concatenate([jnp.zeros(1, its.dtype), its])
    conv = jnp.concatenate([jnp.ones(1, bool), conv])
    res = jnp.concatenate([jnp.zeros(1, res.dtype), res])
    finite = jnp.concatenate([jnp.ones(1, bool), finite])

    bad = ~conv | ~finite
    any_bad = jnp.any(bad)
    first = jnp.where(any_bad, jnp.argmax(bad), -1)
    first_nonfinite = jnp.where(first >= 0, ~finite[jnp.maximum(first, 0)], False)
    result = RESULTS.where(
        any_bad,
        RESULTS.where(first_nonfinite, RESULTS.nonfinite_state, RESULTS.newton_not_converged),
        RESULTS.successful,
    )
    ts = t0 + jnp.arange(loads.shape[0], dtype=dtype) * dt_save_arr
    sol = Solution(ts, qs, vs, its, conv, res, result, first.astype(jnp.int32))
    if throw:
        sol = result.error_if(sol, result != RESULTS.successful)
    return sol
