"""The time loop shared by every adjoint: save intervals, each split into substeps."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._progress import progress_callback
from ._term import AbstractStateTerm


def load_at(t, t_start, p_start, p_end, dt_save, load_fn, args):
    """The known modal load at time t: linear between the interval's samples, or ``load_fn(t, args)``."""
    if load_fn is None:
        frac = (t - t_start) / dt_save
        return p_start + frac * (p_end - p_start)
    return jnp.asarray(load_fn(t, args), p_start.dtype)


def substep_times(t_start, dt_save, substeps, dtype):
    """The substep boundaries of one save interval, t_start + i dt for i = 0..substeps (as the loop forms them)."""
    dt = dt_save / substeps
    return t_start + jnp.arange(substeps + 1).astype(dtype) * dt


def interval_substeps(solver, term, coeffs, carry, t_start, p_start, p_end, *, dt_save, substeps, load_fn, args,
                      keep_substeps=False, with_jacobian=False):
    """Advance (q, v, state) over one save interval.

    Returns (carry, per-substep end states (q, v, state) if ``keep_substeps`` else None, StepStats);
    with ``with_jacobian`` the end states also carry the solver's force Jacobian (cacciola-muscolino).
    """
    dtype = p_start.dtype
    dt = dt_save / substeps

    def substep(c, i):
        q, v, state = c
        extra = {"with_jacobian": True} if with_jacobian else {}
        q1, v1, stats, state1, *jac = solver.step_with_load(
            term, coeffs, t_start + i.astype(dtype) * dt, dt, q, v,
            lambda t: load_at(t, t_start, p_start, p_end, dt_save, load_fn, args), args, state, **extra)
        c1 = (q1, v1, state1)
        return c1, ((*c1, *jac) if keep_substeps else None, stats)

    carry, (states, stats) = jax.lax.scan(substep, carry, jnp.arange(substeps))
    return carry, states, stats


def replay_substeps(solver, term, coeffs, carry, t_start, p_start, p_end, q_implicit, *, dt_save, substeps,
                    load_fn, args):
    """The interval's substeps again from their stored implicit-mode solutions ``q_implicit`` (substeps, n, ...).

    Returns the per-substep end states and force Jacobians (q, v, force, J), each stacked over the substeps,
    as :func:`interval_substeps` with ``keep_substeps`` and ``with_jacobian`` does, without Newton.
    """
    dtype = p_start.dtype
    dt = dt_save / substeps

    def substep(c, xs):
        i, q1_implicit = xs
        q, v, state = c
        q1, v1, f1, jac = solver.replay_step(
            term, coeffs, t_start + i.astype(dtype) * dt, dt, q, v,
            lambda t: load_at(t, t_start, p_start, p_end, dt_save, load_fn, args), args, state, q1_implicit)
        return (q1, v1, f1), (q1, v1, f1, jac)

    _, states = jax.lax.scan(substep, carry, (jnp.arange(substeps), q_implicit))
    return states


def restart_state(solver, term, carry, t, fresh, q_new, v_new, z_new, args):
    """The carry (q, v, state) replaced where ``fresh`` (per case) by a new start (q_new, v_new) at time t.

    A solver's state restarts with it: a state term's internal states from ``z_new``, a modal
    solver's hand-over (the force at the step start) from ``init_state`` at the new start.
    """
    q, v, state = carry
    q1, v1 = jnp.where(fresh, q_new, q), jnp.where(fresh, v_new, v)
    if isinstance(term, AbstractStateTerm):
        state = jnp.where(fresh, z_new, state)
    elif state is not None:
        state = jax.tree.map(lambda new, old: jnp.where(fresh, new, old), solver.init_state(term, t, q1, args), state)
    return q1, v1, state


def run_intervals(solver, term, coeffs, q0, v0, state0, loads, *, load_fn, args, t0, dt_save, substeps,
                  n_intervals, progress=False, checkpoint=False, keep_state=False, keep_implicit=None, restarts=None):
    """Scan over the save intervals.

    Returns per interval end: q, v, (state if ``keep_state``), the largest Newton iteration count, all
    converged, the largest residual and whether the state is finite -- each (n_intervals, ...); with
    ``keep_implicit`` (a function of the stacked substep q), also its value per interval, last.
    ``checkpoint`` rematerialises each interval's substeps in reverse-mode autodiff.  ``restarts``
    (fresh (T, *cases), q (T, l, *cases), v, z0): save samples where the run starts again from the
    given state (several records in one scan); the interval leading there is stepped and discarded.
    """
    dtype = q0.dtype

    def substeps_only(carry, t_start, p_start, p_end):
        carry, states, stats = interval_substeps(
            solver, term, coeffs, carry, t_start, p_start, p_end, dt_save=dt_save, substeps=substeps,
            load_fn=load_fn, args=args, keep_substeps=keep_implicit is not None)
        return carry, (stats, None if keep_implicit is None or states is None else keep_implicit(states[0]))

    if checkpoint:
        # Reverse mode keeps the state at the save times only and re-runs each save interval's
        # substeps (holding their residuals) when it gets there: the stored stacks shrink by the
        # substep count, and the memory traffic of storing them per step was the larger part of
        # a gradient run's excess over its forward run on two devices (stiff: 8.7 -> 5.4x).
        substeps_only = jax.checkpoint(substeps_only, policy=jax.checkpoint_policies.nothing_saveable)

    def interval(carry, xs):
        k, p_start, p_end = xs[:3]
        t_start = t0 + k.astype(dtype) * dt_save
        carry, (stats, implicit) = substeps_only(carry, t_start, p_start, p_end)
        if restarts is not None:
            fresh, q_new, v_new = xs[3:]
            carry = restart_state(solver, term, carry, t_start + dt_save, fresh, q_new, v_new, restarts[3], args)
        if progress:
            progress_callback(k, n_intervals)
        q, v, state = carry
        ok = jnp.all(stats.converged, axis=0)
        finite = jnp.all(jnp.isfinite(q), axis=0) & jnp.all(jnp.isfinite(v), axis=0)
        out = (q, v, state if keep_state else None, jnp.max(stats.iterations, axis=0), ok,
               jnp.max(stats.residual, axis=0), finite)
        return carry, out if keep_implicit is None else (*out, implicit)

    ks = jnp.arange(n_intervals)
    if load_fn is None:
        xs = (ks, loads[:-1], loads[1:])
    else:
        empty = jnp.zeros((n_intervals, 0), dtype)
        xs = (ks, empty, empty)
    if restarts is not None:
        xs = (*xs, restarts[0][1:], restarts[1][1:], restarts[2][1:])
    _, out = jax.lax.scan(interval, (q0, v0, state0), xs)
    return out
