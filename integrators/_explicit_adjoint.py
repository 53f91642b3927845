"""The discrete adjoint of :func:`integrators.integrate` for an explicit solver (``ETDRK4``).

A custom VJP over the whole run, for modal terms and :class:`AbstractStateTerm` (with internal
states z).  The forward pass is the ordinary loop; the carries it keeps are the save-time states
(q, v and the solver's state, z for a state term), which it returns anyway.  The reverse pass goes
through the save intervals last to first: it re-runs an interval's substeps from its start (no
derivatives; none with one substep, whose start is stored), then goes back through them, one
vector-Jacobian product of the explicit step per substep.  Memory besides the outputs: one
interval's substep carries, never a step's stage values for a whole interval (which autodiff
through a checkpointed interval holds).  The same scheme as :mod:`integrators._partitioned_adjoint`
with the save intervals for its blocks (their starts are the outputs here, so nothing else is kept).

Cotangents reach everything the step reads: the step coefficients (so omega, zeta, dt through
``solver.init``), the term's parameters and ``args`` (its functions are closure-converted, so
values they close over too), the load samples or ``load_fn``'s parameters, q0, v0, z0, t0 and
dt_save.  Only the perturbed ones are formed.  With ``restarts`` (several records in one scan) a
restart's state (q, v and z0) takes the cotangent of the stepped end state it replaced.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array

from ._loop import load_at, run_intervals
from ._term import AbstractModalTerm, AbstractStateTerm
from ._tree import add_trees, float_arrays, or_zeros, zeros_like_tree


class _ClosedForceTerm(AbstractModalTerm):
    """A modal term whose force closes over nothing (closure-converted): a custom VJP sees all its inputs.

    An explicit step evaluates the force only (no Jacobian, no restriction to ``nonlinear_modes``)."""

    omega: Array
    zeta: Array
    force_fn: Callable  # closure-converted

    def force(self, t, q, args):
        return self.force_fn(t, q, args)


class _ClosedStateTerm(AbstractStateTerm):
    """A state term whose ``rhs`` closes over nothing (closure-converted): a custom VJP sees all its inputs."""

    omega: Array
    zeta: Array
    rhs_fn: Callable  # closure-converted
    internal: int = eqx.field(static=True)

    @property
    def n_internal(self) -> int:
        return self.internal

    def rhs(self, t, q, v, z, p, args):
        return self.rhs_fn(t, q, v, z, p, args)


def closed_explicit_term(term, t0, q0, v0, state0, p_like, args):
    """The term with its functions closure-converted at example inputs (``p_like``: the load as a step sees it)."""
    if isinstance(term, AbstractStateTerm):
        rhs = eqx.filter_closure_convert(term.rhs, t0, q0, v0, state0, p_like, args)
        return _ClosedStateTerm(term.omega, term.zeta, rhs, term.n_internal)
    if term.is_linear:  # no force, nothing closed over
        return term
    return _ClosedForceTerm(term.omega, term.zeta, eqx.filter_closure_convert(term.force, t0, q0, args))


def explicit_loop(solver, term, coeffs, q0, v0, state0, loads, *, load_fn, args, t0, dt_save, substeps,
                  n_intervals, progress, store_substeps=False, restarts=None):
    """:meth:`DiscreteAdjoint.loop` for a solver whose step JAX differentiates (no Newton iterations).

    ``restarts`` as in :func:`integrators._loop.run_intervals`: where a run starts again, the stepped end
    state is replaced by the restart's (q, v, z0), which then takes the end state's cotangent."""
    if store_substeps:
        raise ValueError(f"DiscreteAdjoint(store_substeps=True) stores implicit solutions; an explicit solver "
                         f"({type(solver).__name__}) has none to store (its re-run is the cheap part): "
                         f"use DiscreteAdjoint()")
    if restarts is not None and not isinstance(term, AbstractStateTerm) and state0 is not None:
        raise ValueError(f"DiscreteAdjoint with restarts= restarts a state term's z or a solver without a "
                         f"hand-over; {type(solver).__name__} hands the force over: use CheckpointAdjoint")
    args = float_arrays(args)
    # the load exactly as the step receives it (a load_fn's own case axes may be fewer than the run's)
    p_like = q0 if load_fn is None else jax.eval_shape(lambda: jnp.asarray(load_fn(t0, args), q0.dtype))
    closed = closed_explicit_term(term, t0, q0, v0, state0, p_like, args)
    closed_load = None if load_fn is None else eqx.filter_closure_convert(load_fn, t0, args)
    params = (coeffs, closed, closed_load, args, t0, dt_save)
    q, v, state, *stats = _explicit((params, loads, q0, v0, state0, restarts), solver, substeps, n_intervals,
                                    progress)
    return (q, v, *stats, state if isinstance(term, AbstractStateTerm) else None)


def _forward(diff, solver, substeps, n_intervals, progress):
    (coeffs, term, load_fn, args, t0, dt_save), loads, q0, v0, state0, restarts = diff
    return run_intervals(solver, term, coeffs, q0, v0, state0, loads, load_fn=load_fn, args=args, t0=t0,
                         dt_save=dt_save, substeps=substeps, n_intervals=n_intervals, progress=progress,
                         keep_state=True, restarts=restarts)


@eqx.filter_custom_vjp
def _explicit(diff, solver, substeps, n_intervals, progress):
    return _forward(diff, solver, substeps, n_intervals, progress)


@_explicit.def_fwd
def _explicit_fwd(perturbed, diff, solver, substeps, n_intervals, progress):
    out = _forward(diff, solver, substeps, n_intervals, progress)
    return out, out[:3]  # the save-time carries (q, v, solver state): every interval's start but the first


@_explicit.def_bwd
def _explicit_bwd(residuals, grad_obj, perturbed, diff, solver, substeps, n_intervals, progress):
    qs, vs, states = residuals
    params, loads, q0, v0, state0, restarts = diff
    # only the perturbed parameters get cotangents (the rest are constants of the step's VJP): a time or a
    # broadcast coefficient that nobody differentiates costs no reduce over the cases per step
    params_dyn, params_static = eqx.partition(params, perturbed[0])
    dtype = q0.dtype
    g_ends = or_zeros(tuple(grad_obj[:3]), (qs, vs, states))

    def step(p_dyn, k, i, carry, pa, pb):
        # one substep exactly as run_intervals forms it
        coeffs, term, load_fn, args, t0, dt_save = eqx.combine(p_dyn, params_static)
        t_start = t0 + k.astype(dtype) * dt_save
        dt = dt_save / substeps
        q, v, state = carry
        q1, v1, _, state1 = solver.step_with_load(
            term, coeffs, t_start + i.astype(dtype) * dt, dt, q, v,
            lambda t: load_at(t, t_start, pa, pb, dt_save, load_fn, args), args, state)
        return q1, v1, state1

    def interval_bwd(carry, xs):
        l_carry, acc, l_z_new = carry
        k, pa, pb, g_end, fresh = xs
        l_carry = add_trees(l_carry, g_end)
        l_new = None
        if fresh is not None:  # a restart at the interval's end took the stepped state's place
            l_new = jax.tree.map(lambda lc: jnp.where(fresh, lc, 0.0), l_carry)
            l_carry = jax.tree.map(lambda lc: jnp.where(fresh, 0.0, lc), l_carry)
            if l_z_new is not None:
                l_z_new = l_z_new + l_new[2]
        # the interval's start: the run's, or the previous interval's end (read in place, not a shifted copy)
        start = jax.tree.map(lambda x0, xs: jnp.where(k == 0, x0, xs[jnp.maximum(k - 1, 0)]), (q0, v0, state0),
                             (qs, vs, states))

        def rerun(c, i):
            return step(params_dyn, k, i, c, pa, pb), c

        # the substeps' starts: the interval's start, then the re-run (its last step's end is the next start)
        if substeps == 1:
            starts = jax.tree.map(lambda a: a[None], start)
        else:
            _, later = jax.lax.scan(rerun, step(params_dyn, k, jnp.array(0), start, pa, pb), jnp.arange(1, substeps))
            starts = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), start, later)

        def step_bwd(c, xs):
            l_c, acc, l_pa, l_pb = c
            i, c_start = xs
            _, vjp = jax.vjp(lambda d, cs, a, b: step(d, k, i, cs, a, b), params_dyn, c_start, pa, pb)
            d_p, d_c, d_pa, d_pb = vjp(l_c)
            return (d_c, add_trees(acc, d_p), l_pa + d_pa, l_pb + d_pb), None

        c0 = (l_carry, acc, jnp.zeros_like(pa), jnp.zeros_like(pb))
        (l_carry, acc, l_pa, l_pb), _ = jax.lax.scan(step_bwd, c0, (jnp.arange(substeps), starts), reverse=True)
        return (l_carry, acc, l_z_new), (l_pa, l_pb, None if l_new is None else l_new[:2])

    if loads is None:  # a load_fn: its parameters are in params
        p_a = p_b = jnp.zeros((n_intervals, 0), dtype)
    else:
        p_a, p_b = loads[:-1], loads[1:]
    fresh = None if restarts is None else restarts[0][1:]
    xs = (jnp.arange(n_intervals), p_a, p_b, g_ends, fresh)
    l_end = zeros_like_tree((q0, v0, state0))
    l_z_new = None if restarts is None or restarts[3] is None else jnp.zeros_like(restarts[3])
    (l_start, acc, l_z_new), (l_pas, l_pbs, l_news) = jax.lax.scan(
        interval_bwd, (l_end, zeros_like_tree(params_dyn), l_z_new), xs, reverse=True)
    loads_bar = None if loads is None else jnp.zeros_like(loads).at[:-1].add(l_pas).at[1:].add(l_pbs)
    restarts_bar = None
    if restarts is not None:  # the restart states' cotangents (the flags have none; the first sample starts no run)
        assert l_news is not None  # the scan returns them with restarts
        l_rq, l_rv = (jnp.concatenate([jnp.zeros_like(x[:1]), ln]) for x, ln in zip(restarts[1:3], l_news))
        restarts_bar = (None, l_rq, l_rv, l_z_new)
    return (acc, loads_bar, *l_start, restarts_bar)
