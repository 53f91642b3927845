"""How reverse-mode derivatives of :func:`integrators.integrate` are formed.

* :class:`CheckpointAdjoint` (the default): JAX autodiff through the time loop,
  each save interval rematerialised.  Works in forward and reverse mode and for
  every solver.
* :class:`DiscreteAdjoint`: a hand-written reverse pass of the Cacciola-Muscolino
  scheme (reverse mode only).  It is the exact derivative of the discrete steps
  (implicit function theorem at each converged Newton solve), formed interval by
  interval from the states at the save times.  The per-mode step coefficients
  collect their cotangents per case and are summed over the cases once, at the
  end, where autodiff of a batch-native run reduces them every step.  For an
  explicit solver (:class:`ETDRK4`, modal and state terms) it is the reverse pass of
  :mod:`integrators._explicit_adjoint`: one vector-Jacobian product of the step per
  substep, the interval's substeps re-run from the stored save-time state.

Both also run :func:`integrators.integrate_coupled` (:meth:`AbstractAdjoint.coupled_loop`):
:class:`DiscreteAdjoint` then runs a reverse pass over the stored save-block states, each step's
vector-Jacobian product taken at its converged solution by the implicit-function theorem (the step's
``solved_step``), never through its Newton iterations.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ._explicit_adjoint import explicit_loop
from ._linalg import solve_small
from ._loop import interval_substeps, load_at, replay_substeps, run_intervals, substep_times
from ._solver import AbstractImplicitSolver
from ._solver._base import implicit_rows, with_implicit_rows
from ._term import AbstractModalTerm, AbstractStateTerm
from ._tree import add_trees, any_leaf, float_arrays, inexact, or_zeros, sum_to, zeros_like_tree

if TYPE_CHECKING:  # _coupled imports this module
    from ._coupled import CoupledRun, CoupledState


class AbstractAdjoint(eqx.Module):
    """Runs the time loop of ``integrate`` and decides how it is differentiated."""

    @abc.abstractmethod
    def loop(self, solver, term, coeffs, q0, v0, state0, loads, *, load_fn, args, t0, dt_save, substeps,
             n_intervals, progress, restarts=None) -> tuple[Array, Array, Array, Array, Array, Array, Any]:
        """Per save interval end: (q, v, max iterations, all converged, max residual, finite, z).

        z: a state term's internal states (None for a modal term); ``restarts`` as in
        :func:`integrators._loop.run_intervals`.
        """

    def coupled_loop(self, run: CoupledRun, state0: CoupledState, y_prev, observed0):
        """The steps of :func:`integrators.integrate_coupled`: (end state, observed, records, flags)."""
        raise NotImplementedError(f"{type(self).__name__} does not run integrate_coupled; "
                                  f"use CheckpointAdjoint or DiscreteAdjoint")


class CheckpointAdjoint(AbstractAdjoint):
    """Autodiff through the loop; ``checkpoint`` keeps only the save-time states in reverse mode.

    The term's force is closure-converted first, so values a force function closes over are
    inputs like any other: the Newton iterations then stop their derivatives too (a closed-over
    traced coefficient used to carry tangents into the while loop, which reverse mode rejects).
    """

    checkpoint: bool = True

    def loop(self, solver, term, coeffs, q0, v0, state0, loads, *, load_fn, args, t0, dt_save, substeps,
             n_intervals, progress, restarts=None) -> tuple[Array, Array, Array, Array, Array, Array, Any]:
        stateful = isinstance(term, AbstractStateTerm)
        # An explicit step has no Newton loop whose closed-over values would need converting (nor a
        # Jacobian to trace: a batch-native force without one has no autodiff Jacobian of its shape).
        explicit = not isinstance(solver, AbstractImplicitSolver)
        closed = term if stateful or explicit else _closed_term(term, t0, q0, args)
        q, v, z, its, ok, res, finite = run_intervals(
            solver, closed, coeffs, q0, v0, state0, loads, load_fn=load_fn, args=args, t0=t0, dt_save=dt_save,
            substeps=substeps, n_intervals=n_intervals, progress=progress, checkpoint=self.checkpoint,
            keep_state=stateful, restarts=restarts)[:7]
        return q, v, its, ok, res, finite, z

    def coupled_loop(self, run, state0, y_prev, observed0):
        # ``checkpoint``: each step rematerialised except its Newton solution and Jacobian
        (_, end, _, observed, flags), records, _, _ = run.scan(run.initial_carry(state0, y_prev, observed0),
                                                               checkpoint=self.checkpoint)
        return end, observed, records, flags


class DiscreteAdjoint(AbstractAdjoint):
    """Hand-written reverse pass of the Cacciola-Muscolino steps (reverse mode only).

    Per save interval (last to first) it re-runs the substeps from the stored
    state (the solver also returns its force Jacobian at each converged point),
    runs the adjoint recursion of the step (one small transposed solve per step;
    see :class:`CacciolaMuscolino` for the step), summing the per-mode step
    coefficients' cotangents in its carry as it goes, and forms the cotangents of the
    force parameters and of the load (one vector-Jacobian product each per
    interval; see :meth:`AbstractModalTerm.force_at_points`).  Gradients equal those of
    :class:`CheckpointAdjoint` up to the Newton tolerance (both take each step's
    Jacobian at its solution).
    Forward-mode autodiff (``jax.jvp``, ``jacfwd``) is not available through it.

    With an explicit solver (:class:`ETDRK4`, which also steps an :class:`AbstractStateTerm`)
    there is no Newton solve: the reverse pass re-runs each save interval's substeps from the
    stored save-time state (q, v, z) and takes one vector-Jacobian product of the step per
    substep (the term's ``force`` or ``rhs`` closure-converted, so values it closes over get
    their cotangents); the gradients equal :class:`CheckpointAdjoint`'s to rounding.  It holds
    one interval's substep states, where autodiff of a checkpointed interval holds the stages of
    all its substeps.  It also runs ``restarts`` (several records in one scan) there.

    ``store_substeps=True`` trades memory for time: the forward run keeps every substep's
    solution on the implicit modes (n_implicit floats per case and substep, where the
    default keeps the save-time states only), and the reverse pass evaluates the force
    and its Jacobian once per substep at them instead of solving each step's Newton
    iterations again.

    For :func:`integrators.integrate_coupled` it keeps each save block's starting state (and, with
    ``store_substeps``, every step's converged unknowns y, m + l floats per case and step); the
    reverse pass re-runs a block's steps from there (their Newton solves, or the stored y), then goes
    back through them, one vector-Jacobian product of the solver's ``solved_step`` and of ``observe``
    per step (the step's Jacobian at its solution, the implicit-function theorem) and one of
    ``record`` per save.  ``observe`` and ``record`` are closure-converted, so values they close over
    get their cotangents too.
    """

    store_substeps: bool = False

    def coupled_loop(self, run, state0, y_prev, observed0):
        observed0 = float_arrays(observed0)
        # the functions' closed-over values become inputs the custom VJP sees
        observe = eqx.filter_closure_convert(run.observe, observed0, state0, state0)
        record = None if run.record is None else eqx.filter_closure_convert(run.record, state0, observed0)
        run = eqx.tree_at(lambda r: (r.args, r.observe, r.record), run, (float_arrays(run.args), observe, record),
                          is_leaf=lambda x: x is None)
        return _discrete_coupled((run, state0, y_prev, observed0), self.store_substeps)

    def loop(self, solver, term, coeffs, q0, v0, state0, loads, *, load_fn, args, t0, dt_save, substeps,
             n_intervals, progress, restarts=None) -> tuple[Array, Array, Array, Array, Array, Array, Any]:
        if not isinstance(solver, AbstractImplicitSolver):  # an explicit step: a VJP of the step per step
            return explicit_loop(solver, term, coeffs, q0, v0, state0, loads, load_fn=load_fn, args=args, t0=t0,
                                 dt_save=dt_save, substeps=substeps, n_intervals=n_intervals, progress=progress,
                                 store_substeps=self.store_substeps, restarts=restarts)
        if restarts is not None:
            raise ValueError("DiscreteAdjoint runs one record from one start with an implicit solver; restarts= "
                             "needs CheckpointAdjoint or an explicit solver (ETDRK4)")
        args = float_arrays(args)
        closed = _closed_term(term, t0, q0, args, points=substeps)
        closed_load = None if load_fn is None else eqx.filter_closure_convert(load_fn, t0, args)
        diff = (coeffs, closed, closed_load, loads, args, q0, v0, state0, t0, dt_save)
        return (*_discrete_loop(diff, solver, substeps, n_intervals, progress, self.store_substeps), None)


class _ClosedTerm(AbstractModalTerm):
    """A term whose force functions close over nothing (closure-converted), so a custom VJP can see all inputs."""

    omega: jax.Array
    zeta: jax.Array
    force_fn: Callable[..., Any]  # force on the implicit modes (all modes when ``modes`` is None)
    force_and_jacobian_fn: Callable[..., Any]
    points_fn: Callable[..., Any] | None  # force_fn at a save interval's substep ends at once (DiscreteAdjoint)
    modes: tuple[int, ...] | None = eqx.field(static=True)

    def force(self, t, q, args):
        if self.modes is None:
            return self.force_fn(t, q, args)
        return with_implicit_rows(self.force_fn(t, implicit_rows(q, self.modes), args), jnp.zeros_like(q), self.modes)

    def force_and_jacobian(self, t, q, args):
        if self.modes is None:
            return self.force_and_jacobian_fn(t, q, args)
        return super().force_and_jacobian(t, q, args)

    def nonlinear_force(self, t, q_nl, args):
        return self.force_fn(t, q_nl, args)

    def nonlinear_force_and_jacobian(self, t, q_nl, args):
        return self.force_and_jacobian_fn(t, q_nl, args)

    @property
    def nonlinear_modes(self):
        return self.modes


def _closed_term(term, t0, q0, args, points=None):
    """The term with closure-converted force functions; ``points``: also the force at that many points at once."""
    modes = term.nonlinear_modes
    omega, zeta = term.omega, term.zeta
    if term.is_linear:  # no force to convert (and solvers may still ask a linear term for its zero force)
        return term
    if modes is None:
        f, fj, fp, q_ex = term.force, term.force_and_jacobian, term.force_at_points, q0
    else:
        f, fj, fp = term.nonlinear_force, term.nonlinear_force_and_jacobian, term.nonlinear_force_at_points
        q_ex = q0[np.asarray(modes)]
    points_fn = None
    if points is not None:
        t_ex = jnp.broadcast_to(jnp.asarray(t0), (points,))
        points_fn = eqx.filter_closure_convert(fp, t_ex, jnp.broadcast_to(q_ex, (points,) + q_ex.shape), args)
    return _ClosedTerm(omega, zeta, eqx.filter_closure_convert(f, t0, q_ex, args),
                       eqx.filter_closure_convert(fj, t0, q_ex, args), points_fn, modes)


def _forward(diff, solver, substeps, n_intervals, progress, store=False):
    diff = float_arrays(diff)
    coeffs, term, load_fn, loads, args, q0, v0, state0, t0, dt_save = diff
    keep = None
    if store and not term.is_linear:
        keep = lambda q1s: implicit_rows(q1s, term.nonlinear_modes, axis=1)  # noqa: E731
    return run_intervals(solver, term, coeffs, q0, v0, state0, loads, load_fn=load_fn, args=args, t0=t0,
                         dt_save=dt_save, substeps=substeps, n_intervals=n_intervals, progress=progress,
                         keep_state=True, keep_implicit=keep)


@eqx.filter_custom_vjp
def _discrete_loop(diff, solver, substeps, n_intervals, progress, store):
    q, v, _, *stats = _forward(diff, solver, substeps, n_intervals, progress)
    return (q, v, *stats)


@_discrete_loop.def_fwd
def _discrete_fwd(perturbed, diff, solver, substeps, n_intervals, progress, store):
    q, v, f, *stats = _forward(diff, solver, substeps, n_intervals, progress, store)
    implicit = stats.pop() if store and f is not None else None
    modes = diff[1].nonlinear_modes
    if f is not None and modes is not None:  # the force is zero off its modes: keep those rows only
        f = implicit_rows(f, modes, axis=1)
    return (q, v, *stats), (q, v, f, implicit)




@_discrete_loop.def_bwd
def _discrete_bwd(residuals, grad_obj, perturbed, diff, solver, substeps, n_intervals, progress, store):
    qs, vs, fs, implicit = residuals
    diff = float_arrays(diff)
    coeffs, term, load_fn, loads, args, q0, v0, state0, t0, dt_save = diff
    p_coeffs, p_term, p_load, p_loads, p_args, p_q0, p_v0, p_state0, p_t0, p_dt = perturbed
    dtype = q0.dtype
    g_q = jnp.zeros_like(qs) if grad_obj[0] is None else grad_obj[0]
    g_v = jnp.zeros_like(vs) if grad_obj[1] is None else grad_obj[1]

    theta, g0, g1 = coeffs
    th00, th01, th10, th11 = theta[..., 0, 0], theta[..., 0, 1], theta[..., 1, 0], theta[..., 1, 1]
    g0q, g0v, g1q, g1v = g0[..., 0], g0[..., 1], g1[..., 0], g1[..., 1]
    linear = term.is_linear
    modes = term.nonlinear_modes
    n = q0.shape[0] if modes is None else len(modes)
    batch = q0.shape[1:]

    def part(x, axis=0):
        return implicit_rows(x, modes, axis)

    def full(x_sub, into):
        return with_implicit_rows(x_sub, into, modes)

    want_coeffs, want_time = any_leaf(p_coeffs), any_leaf(p_t0) or any_leaf(p_dt)
    # Only the force's own parameters get cotangents here, on the copy that ``points_fn`` holds (all
    # copies of a closed-over value are the same input to the caller): the converged steps do not depend
    # on the Jacobian function's (it only steers Newton), and omega, zeta act through ``coeffs``.
    # Returning None (a symbolic zero) for the others spares the caller the transpose of building them.
    p_force = jax.tree.map(lambda _: False, p_term)
    if not linear:
        p_force = eqx.tree_at(lambda t: t.points_fn, p_force, p_term.points_fn)
    term_dyn, term_static = eqx.partition(term, p_force)
    args_dyn, args_static = eqx.partition(args, p_args)
    load_dyn, load_static = eqx.partition(load_fn, p_load)
    want_force_params = not linear and (any_leaf(p_force) or any_leaf(p_args) or want_time)
    want_load_params = load_fn is not None and (any_leaf(p_load) or any_leaf(p_args) or want_time)
    eye = jnp.eye(n, dtype=dtype).reshape((n, n) + (1,) * len(batch))
    s = substeps

    def vjp_with_time(fn, primals, ts, cotangent):
        # (cotangents of primals..., of the times ts); the times' only when asked for (a reduce over every case)
        if want_time:
            _, vjp = jax.vjp(fn, *primals, ts)
            return vjp(cotangent)
        _, vjp = jax.vjp(lambda *p: fn(*p, ts), *primals)
        return (*vjp(cotangent), jnp.zeros(ts.shape, dtype))

    def force_vjp(ts, qs_n, c1s, trm_dyn, a_dyn):
        # cotangents of the force's parameters (and its times) for cotangents c1s of f(ts[i], qs_n[i])
        def force(d, a, tt):
            return eqx.combine(d, term_static).points_fn(tt, qs_n, eqx.combine(a, args_static))

        return vjp_with_time(force, (trm_dyn, a_dyn), ts, c1s)

    def interval_bwd(carry, xs):
        lq, lv, lf, acc = carry
        k, qa, va, fa, pa, pb, gqk, gvk, q_implicit = xs
        fa = None if linear else full(fa, jnp.zeros_like(qa))
        lq, lv = lq + gqk, lv + gvk
        t_start = t0 + k.astype(dtype) * dt_save
        if q_implicit is None:
            _, states, _ = interval_substeps(
                solver, term, coeffs, (qa, va, fa), t_start, pa, pb, dt_save=dt_save, substeps=s,
                load_fn=load_fn, args=args, keep_substeps=True, with_jacobian=True)
            assert states is not None  # keep_substeps
            q1s, v1s, f1s, jacs = states
        else:
            q1s, v1s, f1s, jacs = replay_substeps(solver, term, coeffs, (qa, va, fa), t_start, pa, pb, q_implicit,
                                                  dt_save=dt_save, substeps=s, load_fn=load_fn, args=args)
        qp = jnp.concatenate([qa[None], q1s])  # the interval's s + 1 points
        vp = jnp.concatenate([va[None], v1s])
        ts = substep_times(t_start, dt_save, s, dtype)
        pp = jnp.stack([load_at(ts[i], t_start, pa, pb, dt_save, load_fn, args) for i in range(s + 1)])
        fp = None if fa is None else jnp.concatenate([fa[None], f1s])
        dts_ddt = k.astype(dtype) + jnp.arange(s + 1).astype(dtype) / s  # d ts / d dt_save

        def step_bwd(c, xs):
            # Cotangents (lq, lv) of the step's end state and lf of its end-point force (from the next step),
            # and the per-mode coefficients' cotangents summed over the later steps (None when not wanted);
            # jac: the force Jacobian at the step's end point, x: the step's (q0, v0, n0, m1).
            lq, lv, lf, sums = c
            jac, x = xs
            if linear:
                w = lq
            else:
                # q1 = b + g1q f(q1), f1 = f(q1): c1 is the cotangent of f(q1) in all its uses,
                # (I - g1q J^T) c1 = g1q lq + lf + g1v lv, and the base point b gets w = lq + J^T c1.
                g1q_n = part(g1q)
                rhs = g1q_n * part(lq) + lf + part(g1v) * part(lv)
                c1 = solve_small(eye - g1q_n[:, None] * jnp.swapaxes(jac, 0, 1), rhs)
                jtc = jac[0] * c1[0]
                for i in range(1, n):
                    jtc = jtc + jac[i] * c1[i]
                w = full(part(lq) + jtc, lq)
            lq0 = th00 * w + th10 * lv
            lv0 = th01 * w + th11 * lv
            lp0 = g0q * w + g0v * lv  # also the cotangent of the start-point force
            lp1 = g1q * w + g1v * lv
            if sums is not None:
                # theta's (00, 01), g0q, g1q from w and theta's (10, 11), g0v, g1v from lv, per case: a
                # multiply-add in the carry (no per-step stacks of w and lv), the cases summed once at the end
                sums = tuple(a_ + b_ * x_ for a_, b_, x_ in zip(sums, (w,) * 4 + (lv,) * 4, x + x))
            return (lq0, lv0, None if linear else part(lp0), sums), (lp0, lp1, None if linear else c1)

        # the Jacobians of the re-run's last Newton evaluations: at q1 to within the Newton tolerance
        step_jacs = jnp.zeros((s, 0), dtype) if linear else jacs
        step_x = None
        if want_coeffs:
            n0s = pp[:-1] if fp is None else pp[:-1] + fp[:-1]
            m1s = pp[1:] if fp is None else pp[1:] + fp[1:]
            step_x = (qp[:-1], vp[:-1], n0s, m1s)
        # A rolled loop: unrolling it and the re-run's (unroll=True) made the benchmark's non-stiff gradient
        # (10 substeps) about 2x slower.
        (lq, lv, lf, sums), (lp0s, lp1s, c1s) = jax.lax.scan(step_bwd, (lq, lv, lf, acc["coeffs"]),
                                                             (step_jacs, step_x), reverse=True)
        acc = dict(acc, coeffs=sums)
        if want_force_params:
            # One product per interval: one per block of ten intervals (their points stacked) was no faster on
            # either benchmark workload (B = 4096), so its cost is its work, not a fixed cost per call.
            d_term, d_args, d_t = force_vjp(ts[1:], part(q1s, axis=1), c1s, term_dyn, args_dyn)
            acc["term"] = add_trees(acc["term"], d_term)
            acc["args"] = add_trees(acc["args"], d_args)
            acc["t"] = acc["t"] + jnp.sum(d_t)
            acc["t_dt"] = acc["t_dt"] + jnp.sum(dts_ddt[1:] * d_t)

        # each point's load cotangent: from the step it starts and the step it ends
        lpp = jnp.concatenate([lp0s[:1], lp0s[1:] + lp1s[:-1], lp1s[-1:]])
        if want_load_params:
            # one product over the interval's points (a single reduce over points and cases)
            def loads(d, a, tt):
                fn, a = eqx.combine(d, load_static), eqx.combine(a, args_static)
                return jax.vmap(lambda t: jnp.asarray(fn(t, a), dtype))(tt)

            if want_time:
                _, vjp = jax.vjp(loads, load_dyn, args_dyn, ts)
                d_load, d_args, d_t = vjp(lpp)
            else:
                _, vjp = jax.vjp(lambda d, a: loads(d, a, ts), load_dyn, args_dyn)
                (d_load, d_args), d_t = vjp(lpp), jnp.zeros(s + 1, dtype)
            acc["load"] = add_trees(acc["load"], d_load)
            acc["args"] = add_trees(acc["args"], d_args)
            acc["t"] = acc["t"] + jnp.sum(d_t)
            acc["t_dt"] = acc["t_dt"] + jnp.sum(dts_ddt * d_t)
        if load_fn is None:
            frac = ((ts - t_start) / dt_save).reshape((-1,) + (1,) * (lpp.ndim - 1))
            ys = (jnp.sum((1 - frac) * lpp, axis=0), jnp.sum(frac * lpp, axis=0))
        else:
            ys = None
        return (lq, lv, lf, acc), ys

    acc0 = {
        "coeffs": tuple(jnp.zeros_like(q0) for _ in range(8)) if want_coeffs else None,
        "term": zeros_like_tree(term_dyn),
        "args": zeros_like_tree(args_dyn),
        "load": zeros_like_tree(load_dyn),
        "t": jnp.zeros((), dtype),  # d loss / d t summed over the evaluation times, and weighted by d t / d dt_save
        "t_dt": jnp.zeros((), dtype),
    }
    q_start = jnp.concatenate([q0[None], qs[:-1]])
    v_start = jnp.concatenate([v0[None], vs[:-1]])
    f_start = None if linear else jnp.concatenate([part(state0)[None], fs[:-1]])
    if load_fn is None:
        p_a, p_b = loads[:-1], loads[1:]
    else:
        p_a = p_b = jnp.zeros((n_intervals, 0), dtype)
    lf0 = None if linear else jnp.zeros((n,) + batch, dtype)
    xs = (jnp.arange(n_intervals), q_start, v_start, f_start, p_a, p_b, g_q, g_v, implicit)
    (lq, lv, lf, acc), ys = jax.lax.scan(interval_bwd, (jnp.zeros_like(q0), jnp.zeros_like(v0), lf0, acc0), xs,
                                         reverse=True)

    coeffs_bar = jax.tree.map(lambda _: None, coeffs)
    if want_coeffs:
        d00, d01, dg0q, dg1q, d10, d11, dg0v, dg1v = acc["coeffs"]
        theta_bar = jnp.stack([jnp.stack([d00, d01], -1), jnp.stack([d10, d11], -1)], -2)
        coeffs_bar = (sum_to(theta_bar, theta.shape), sum_to(jnp.stack([dg0q, dg0v], -1), g0.shape),
                      sum_to(jnp.stack([dg1q, dg1v], -1), g1.shape))
    loads_bar = None
    if load_fn is None and any_leaf(p_loads):
        assert ys is not None  # the scan's per-interval load cotangents
        starts, ends = ys
        loads_bar = jnp.zeros_like(loads).at[:-1].add(starts).at[1:].add(ends)
    state0_bar = None if linear else full(lf, jnp.zeros_like(state0))
    return (coeffs_bar, acc["term"], acc["load"], loads_bar, acc["args"], lq, lv, state0_bar,
            acc["t"] if want_time else None, acc["t_dt"] if want_time else None)


# ----------------------------------------------------------------------------- coupled runs
@eqx.filter_custom_vjp
def _discrete_coupled(diff, store):
    # (as in _forward: a value traced from a Python float comes back a Python scalar here, which a
    # closure-converted function -- a state term's right-hand side -- would take for a static argument)
    run, state0, y_prev, observed0 = float_arrays(diff)
    (_, end, _, observed, flags), records, _, _ = run.scan(run.initial_carry(state0, y_prev, observed0))
    return end, observed, records, flags


@_discrete_coupled.def_fwd
def _discrete_coupled_fwd(perturbed, diff, store):
    run, state0, y_prev, observed0 = float_arrays(diff)
    (_, end, _, observed, flags), records, starts, ys = run.scan(
        run.initial_carry(state0, y_prev, observed0), keep_blocks=True, keep_unknowns=store)
    return (end, observed, records, flags), (starts, ys)


@_discrete_coupled.def_bwd
def _discrete_coupled_bwd(residuals, grad_obj, perturbed, diff, store):
    starts, ys = residuals
    run, state0, y_prev, observed0 = float_arrays(diff)
    g_end, g_observed, g_records, _ = grad_obj
    run_dyn, run_static = inexact(run)
    save_every = run.save_every

    def block_bwd(carry, xs):
        l_end, l_obs, acc = carry
        i, (start, y_before, observed), ys_block, g_record = xs
        k0 = i * save_every
        if ys_block is None:  # the block's Newton solves again, from its stored start
            def rerun(c, _):
                nxt, y = run.step(c)
                return nxt, (c[1], c[3], y)

            first = (k0, *run.initial_carry(start, y_before, observed)[1:])
            last, per_step = jax.lax.scan(rerun, first, None, length=save_every)
            end_i, obs_i = last[1], last[3]
        else:
            def replay(c, y):
                return run.replayed_step(*c, y), (*c, y)

            (end_i, obs_i), per_step = jax.lax.scan(replay, (start, observed), ys_block)
        if run.record is not None:  # the save at the block's end
            obs_dyn, obs_rest = inexact(obs_i)

            def record(d, s, o):
                return inexact(eqx.combine(d, run_static).record(s, eqx.combine(o, obs_rest)))[0]

            _, vjp = jax.vjp(record, run_dyn, end_i, obs_dyn)
            d_run, d_end, d_obs = vjp(g_record)
            acc, l_end, l_obs = add_trees(acc, d_run), add_trees(l_end, d_end), add_trees(l_obs, d_obs)

        def step_bwd(c, xs):
            l_end, l_obs, acc = c
            j, s, o, y = xs
            o_dyn, o_rest = inexact(o)

            def solved(d, s, od):
                end, obs = eqx.combine(d, run_static).solved_step(k0 + j, s, eqx.combine(od, o_rest), y)
                return end, inexact(obs)[0]

            _, vjp = jax.vjp(solved, run_dyn, s, o_dyn)
            d_run, d_start, d_obs = vjp((l_end, l_obs))
            return (d_start, d_obs, add_trees(acc, d_run)), None

        (l_end, l_obs, acc), _ = jax.lax.scan(step_bwd, (l_end, l_obs, acc), (jnp.arange(save_every, dtype=jnp.int32), *per_step),
                                              reverse=True)
        return (l_end, l_obs, acc), None

    # observed keeps its shapes from step to step (a scan carry), so observed0 shapes its cotangents
    obs_like = inexact(observed0)[0]
    g_rec = None
    if run.record is not None:
        one = jax.eval_shape(lambda: inexact(run.record(state0, observed0))[0])
        g_rec = or_zeros(g_records, jax.tree.map(
            lambda x: jax.ShapeDtypeStruct((run.n_saves,) + x.shape, x.dtype), one))
    carry0 = (or_zeros(g_end, state0), or_zeros(g_observed, obs_like), zeros_like_tree(run_dyn))
    (l_state0, l_obs0, acc), _ = jax.lax.scan(block_bwd, carry0, (jnp.arange(run.n_saves, dtype=jnp.int32), starts, ys, g_rec),
                                              reverse=True)
    return acc, l_state0, None, l_obs0
