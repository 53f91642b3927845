"""Fixed-step integration of a modal term with ``lax.scan``, jit/vmap/grad-ready."""

from __future__ import annotations

from typing import Any, cast

import jax
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer

from ._adjoint import AbstractAdjoint, CheckpointAdjoint
from ._config import is_host_float64, warn_if_float64_disabled, x64_enabled
from ._results import RESULTS, where_results
from ._solution import Solution
from ._solver import AbstractModalSolver, CacciolaMuscolino
from ._state_coupled import state_term_loop
from ._term import AbstractModalTerm, AbstractStateTerm


def _concrete(x) -> bool:
    return not isinstance(x, Tracer)


def _check_inputs(term, q0, v0, loads, dt_save, substeps, batch):
    if not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    if _concrete(dt_save) and not (np.asarray(dt_save) > 0):
        raise ValueError(f"dt_save must be > 0 (seconds), got {dt_save!r}")
    n_modes = term.omega.shape[0]
    want = (n_modes,) + batch
    if q0.shape != want or v0.shape != want:
        raise ValueError(
            f"q0 and v0 must have shape {want} (modes first, then case axes), got {q0.shape} and {v0.shape}"
        )
    if loads.ndim < 2 or loads.shape[1] != n_modes or loads.shape[0] < 2:
        raise ValueError(
            f"loads must have shape (n_samples >= 2, {n_modes}, *cases) (modal load per sample), got {loads.shape}"
        )
    for name, arr in (("loads", loads), ("q0", q0), ("v0", v0)):
        # On the host: under an outer jit a jnp test of a concrete constant would itself be traced.
        if _concrete(arr) and not np.all(np.isfinite(np.asarray(arr))):
            raise ValueError(f"{name} contains NaN or inf")




def _restart_inputs(restarts, restart_q, restart_v, z0, n_total, state_shape, dtype):
    """(fresh (T, *cases), q (T, l, *cases), v, z0) for the loop, checked against the run's shapes."""
    fresh = jnp.asarray(restarts)
    if fresh.dtype != bool or fresh.shape[:1] != (n_total,):
        raise ValueError(f"restarts must be a bool array of shape ({n_total}, *cases) (one flag per save sample), "
                         f"got {fresh.dtype} {fresh.shape}")
    out = []
    for name, x in (("restart_q", restart_q), ("restart_v", restart_v)):
        if x is None:
            out.append(jnp.zeros((n_total,) + state_shape, dtype))
            continue
        x = jnp.asarray(x, dtype)
        if x.shape[:2] != (n_total, state_shape[0]):
            raise ValueError(f"{name} must have shape ({n_total}, {state_shape[0]}, *cases), got {x.shape}")
        out.append(jnp.broadcast_to(x, (n_total,) + state_shape))
    return fresh, out[0], out[1], z0


def integrate(
    term: AbstractModalTerm | AbstractStateTerm,
    solver: AbstractModalSolver | None = None,
    *,
    loads=None,
    dt_save,
    load_fn=None,
    n_save: int | None = None,
    q0=None,
    v0=None,
    substeps: int = 1,
    t0=0.0,
    z0=None,
    restarts=None,
    restart_q=None,
    restart_v=None,
    args: Any = None,
    checkpoint: bool = True,
    adjoint: AbstractAdjoint | None = None,
    throw: bool = True,
    progress: bool = False,
) -> Solution:
    """Integrate q'' + 2 zeta omega q' + omega^2 q = p(t) + term.force(t, q, args) (or a state term's n).

    Single case: q0, v0 of shape (l,), loads (T, l).  Batch-native runs put the
    cases on trailing axes everywhere -- q0 (l, *cases), loads (T, l, *cases),
    omega/zeta/force coefficients (l, ...) or (l, ..., *cases) -- so each step
    is contiguous work over all cases (several times faster on a CPU than
    ``vmap``, whose batch axis comes first).  Results carry the same axes.

    The known modal load p is either ``loads``, samples at the save times
    t0 + k dt_save (k = 0..T-1) taken as linear in between (the papers'
    assumption, for which the linear step is exact), or ``load_fn(t, args)``, a
    function evaluated wherever the solver needs it (with ``n_save`` = T; use
    it for smooth loads with the fourth-order solver).  Each save interval is
    split into ``substeps`` steps of dt = dt_save / substeps.

    Returns q, v at the save times and per-interval solver diagnostics.  With
    ``throw=True`` a failed solve raises (also under jit); with ``throw=False``
    it is reported in ``Solution.result`` / ``first_failure``.  ``checkpoint``
    rematerialises each save interval in reverse mode: the state is kept at
    the save times only, and a Newton solve is never stored or differentiated
    through its iterations (the solver's update is differentiated implicitly).
    ``adjoint`` picks how derivatives are formed: autodiff through the loop
    (:class:`CheckpointAdjoint`, the default, built from ``checkpoint``) or the
    hand-written reverse pass of the steps (:class:`DiscreteAdjoint`, reverse mode
    only, the faster choice for ``jax.grad`` of large batches), for both solvers
    and for state terms too (``restarts`` with an explicit solver only).

    An :class:`AbstractStateTerm` (velocity-dependent forces, internal states z, a mass
    matrix) is stepped by either solver: :class:`ETDRK4` (explicit) or :class:`CacciolaMuscolino`
    (implicit, through the coupled step of :func:`integrate_coupled` with z the rates of auxiliary
    coordinates: the trapezoidal rule for z, Newton on (z'_1, n_1) with the solver's ``rtol``,
    ``atol`` and ``max_iterations``; both adjoints; per-interval iterations and residuals as for a
    modal term).  ``z0`` (m, *cases) starts its internal states (zeros by default) and
    ``Solution.z`` returns them.  ``restarts`` (T, *cases) bool marks save samples where a new run
    starts from ``restart_q`` / ``restart_v`` ((T, l, *cases), zeros by default) with the internal
    states at ``z0``: several records or segments in one scan (the interval leading to a restart is
    stepped and discarded; not with :class:`DiscreteAdjoint` and an implicit solver, and not for a
    state term under :class:`CacciolaMuscolino`).
    """
    solver = CacciolaMuscolino() if solver is None else solver
    stateful = isinstance(term, AbstractStateTerm)
    # the implicit scheme steps a state term as a coupled term (z the rates of auxiliary coordinates)
    via_coupled = stateful and solver.state_terms_as_coupled
    if stateful and not (solver.steps_state_terms or via_coupled):
        raise ValueError(
            f"term is an AbstractStateTerm (forces of q' or internal states), which solver={type(solver).__name__} "
            f"cannot step; use integrators.CacciolaMuscolino() or integrators.ETDRK4()")
    if via_coupled and restarts is not None:
        raise ValueError("restarts= is not available for an AbstractStateTerm under CacciolaMuscolino "
                         "(one record from one start); use integrators.ETDRK4() or separate runs")
    if not stateful and z0 is not None:
        raise ValueError("z0 (internal states) is for an AbstractStateTerm; this term has none")
    if not x64_enabled() and any(is_host_float64(x) for x in (term.omega, loads, q0, v0)):
        warn_if_float64_disabled("integrate (given float64 NumPy data)")
    n_modes = term.omega.shape[0]
    if (loads is None) == (load_fn is None):
        raise ValueError(
            "give exactly one of loads (samples, shape (T, l, *cases)) or load_fn (callable t, args -> (l, *cases))"
        )
    if load_fn is not None:
        if n_save is None or int(n_save) < 2:
            raise ValueError(f"n_save must be an integer >= 2 with load_fn, got {n_save!r}")
        dtype = jnp.result_type(term.omega.dtype)
        n_total = int(n_save)
        load_batch = tuple(jax.eval_shape(lambda t: jnp.asarray(load_fn(t, args)), jnp.asarray(t0, dtype)).shape[1:])
    else:
        loads = jnp.asarray(loads)
        dtype = jnp.result_type(term.omega.dtype, loads.dtype)
        loads = loads.astype(dtype)
        n_total = loads.shape[0]
        load_batch = loads.shape[2:]
    for name, x in (("q0", q0), ("v0", v0)):
        if x is not None and (jnp.ndim(x) < 1 or jnp.shape(x)[0] != n_modes):
            raise ValueError(f"{name} must have shape ({n_modes}, *cases) (modes first), got {jnp.shape(x)}")
    # Case axes (batch-native runs) trail the mode axis everywhere: q (l, *batch).
    shapes = [load_batch, term.omega.shape[1:]]
    shapes += [jnp.shape(x)[1:] for x in (q0, v0) if x is not None]
    batch = tuple(jnp.broadcast_shapes(*shapes))
    q0 = (
        jnp.zeros((n_modes,) + batch, dtype)
        if q0 is None
        else jnp.broadcast_to(jnp.asarray(q0, dtype), (n_modes,) + batch)
    )
    v0 = (
        jnp.zeros((n_modes,) + batch, dtype)
        if v0 is None
        else jnp.broadcast_to(jnp.asarray(v0, dtype), (n_modes,) + batch)
    )
    if loads is not None and loads.shape[2:] != batch and loads.ndim >= 2:
        loads = jnp.broadcast_to(loads, loads.shape[:2] + batch)
    sample_loads = loads if loads is not None else jnp.zeros((2, n_modes) + batch, dtype)
    _check_inputs(term, q0, v0, sample_loads, dt_save, substeps, batch)
    dt_save_arr = jnp.asarray(dt_save, dtype)
    dt = dt_save_arr / substeps
    t0 = jnp.asarray(t0, dtype)
    coeffs = None if via_coupled else solver.init(term, dt, len(batch))
    n_intervals = n_total - 1
    if stateful:
        z_shape = (term.n_internal,) + batch
        z0 = jnp.zeros(z_shape, dtype) if z0 is None else jnp.asarray(z0, dtype)
        try:
            z0 = jnp.broadcast_to(z0, z_shape)
        except ValueError:
            raise ValueError(f"z0 must have shape {z_shape} (internal states first, then case axes), "
                             f"got {z0.shape}") from None
    if restarts is not None:
        restarts = _restart_inputs(restarts, restart_q, restart_v, z0, n_total, (n_modes,) + batch, dtype)
    elif restart_q is not None or restart_v is not None:
        raise ValueError("restart_q / restart_v need restarts= (which save samples start again)")

    if adjoint is None:
        adjoint = CheckpointAdjoint(checkpoint)
    elif not isinstance(adjoint, AbstractAdjoint):
        raise TypeError(f"adjoint must be an AbstractAdjoint (CheckpointAdjoint(), DiscreteAdjoint()), got {adjoint!r}")
    if via_coupled:
        assert isinstance(term, AbstractStateTerm)  # (for the checker)
        qs, vs, its, conv, res, finite, zs = state_term_loop(
            cast(CacciolaMuscolino, solver), term, q0, v0, z0, loads, load_fn=load_fn, args=args, t0=t0, dt_save=dt_save_arr,
            substeps=substeps, n_intervals=n_intervals, progress=progress, adjoint=adjoint)
    else:
        state0 = z0 if stateful else solver.init_state(term, t0, q0, args)
        qs, vs, its, conv, res, finite, zs = adjoint.loop(
            solver, term, coeffs, q0, v0, state0, loads, load_fn=load_fn, args=args, t0=t0, dt_save=dt_save_arr,
            substeps=substeps, n_intervals=n_intervals, progress=progress, restarts=restarts)
    if z0 is not None:
        zs = jnp.concatenate([z0[None], zs])
    qs = jnp.concatenate([q0[None], qs])
    vs = jnp.concatenate([v0[None], vs])
    its = jnp.concatenate([jnp.zeros((1,) + batch, its.dtype), its])
    conv = jnp.concatenate([jnp.ones((1,) + batch, bool), conv])
    res = jnp.concatenate([jnp.zeros((1,) + batch, res.dtype), res])
    finite = jnp.concatenate([jnp.ones((1,) + batch, bool), finite])

    bad = ~conv | ~finite
    any_bad = jnp.any(bad, axis=0)
    first = jnp.where(any_bad, jnp.argmax(bad, axis=0), -1)
    first_nonfinite = jnp.where(
        first >= 0, ~jnp.take_along_axis(finite, jnp.maximum(first, 0)[None], axis=0)[0], False
    )
    failure = where_results(first_nonfinite, RESULTS.nonfinite_state, RESULTS.newton_not_converged)
    result = where_results(any_bad, failure, RESULTS.successful)
    ts = t0 + jnp.arange(n_total, dtype=dtype) * dt_save_arr
    sol = Solution(ts, qs, vs, its, conv, res, result, first.astype(jnp.int32), zs if z0 is not None else None)
    if throw:
        sol = result.error_if(sol, jnp.any(result != RESULTS.successful))
    return sol
