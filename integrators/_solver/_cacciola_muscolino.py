"""The papers' scheme: Cacciola-Muscolino transition-matrix step with Newton-Raphson.

Seed eq. 25 with the state-dependent force evaluated at both ends of the step
(trapezoid-like weights Gamma0, Gamma1 that are exact for linear-in-time loads):

    z1 = Theta0 z0 + Gamma0 e2 (p0 + f(q0)) + Gamma1 e2 (p1 + f(q1)).

f enters through e2 only, so the implicit unknown is q1 (l unknowns):
R(q1) = q1 - b_q - g1_q * f(q1) = 0, solved by Newton (eqs. 31-36) with the
update-norm criterion of eq. 37; v1 then follows explicitly.  Exact for f = 0;
second order otherwise.
"""

from __future__ import annotations

from typing import ClassVar

import jax
import jax.numpy as jnp

from .._linalg import materialize, solve_small
from .._newton import solve_with_fast_path
from .._transition import forcing_columns, transition_matrix
from ._base import AbstractImplicitSolver, StepStats, expand_modes, implicit_rows, with_implicit_rows


class CacciolaMuscolino(AbstractImplicitSolver):
    """Transition-matrix step (seed eqs. 25-37); Newton on the implicit part.

    The implicit unknown q1 solves R(q) = q - b - g1 f(t1, q) = 0.  Newton
    starts from the explicit predictor (the force frozen at t0) with the
    Jacobian J there, and every update after the first is made with that J
    (for the small g1 of a step, the simplified iteration contracts by
    ~|g1 (J(q1) - J)| per update).  The step has converged when an update is
    small, ||dq||_2 <= atol + rtol ||q||_2 (eq. 37 on the update); that update
    is still applied.

    Fast path: one Jacobian, one update, and one differentiable update whose
    size is the convergence test -- one force-and-Jacobian and one force
    evaluation per step, which is all a smooth response needs.  Cases that
    fail the test continue with full Newton (``max_iterations`` Jacobians at
    most), and only then.  The last update is differentiated implicitly
    (-J^-1 dR/dparams with J the Jacobian at the step's solution, evaluated only
    when differentiating), never through the iterations.  The force
    at (t1, q1) follows from the last evaluation (f + J_f dq, exact to the
    square of that small update) and is handed to the next step.

    An :class:`integrators.AbstractStateTerm` is not stepped here: :func:`integrators.integrate`
    runs it through the coupled form of the same scheme (``integrators._state_coupled``), with
    this solver's ``rtol``, ``atol`` and ``max_iterations``.
    """

    rtol: float = 1e-8
    atol: float = 1e-14
    max_iterations: int = 20

    order: ClassVar[int] = 2
    name: ClassVar[str] = "cacciola-muscolino"
    state_terms_as_coupled: ClassVar[bool] = True

    def __check_init__(self):
        if not (self.max_iterations >= 1):
            raise ValueError(f"max_iterations must be >= 1, got {self.max_iterations}")
        if not (self.rtol >= 0 and self.atol >= 0):
            raise ValueError("rtol and atol must be non-negative")

    def init(self, term, dt, batch_ndim: int = 0):
        omega = expand_modes(term.omega, batch_ndim)
        zeta = expand_modes(term.zeta, batch_ndim)
        theta = transition_matrix(omega, zeta, dt)
        cols = forcing_columns(omega, zeta, dt, 2)
        g1 = cols[..., 1]  # Gamma1 e2, (l, *batch, 2)
        g0 = cols[..., 0] - g1  # Gamma0 e2
        return theta, g0, g1

    def init_state(self, term, t0, q0, args):
        # The force at the start of the step; each step returns the one at its end.
        return None if term.is_linear else term.force(t0, q0, args)

    @staticmethod
    def _explicit_part(term, coeffs, t0, dt, q0, v0, load_fn, args, state):
        """(f0, base_q, base_v): z1 = base + Gamma1 e2 f(q1), all of the step but the end-point force."""
        theta, g0, g1 = coeffs
        p0, p1 = load_fn(t0), load_fn(t0 + dt)
        f0 = None if term.is_linear else (term.force(t0, q0, args) if state is None else state)
        n0 = p0 if f0 is None else p0 + f0
        base_q = theta[..., 0, 0] * q0 + theta[..., 0, 1] * v0 + g0[..., 0] * n0 + g1[..., 0] * p1
        base_v = theta[..., 1, 0] * q0 + theta[..., 1, 1] * v0 + g0[..., 1] * n0 + g1[..., 1] * p1
        return f0, base_q, base_v

    def replay_step(self, term, coeffs, t0, dt, q0, v0, load_fn, args, state, q1_implicit):
        """The step again, from its solution on the implicit modes (as a forward run stored it): no Newton.

        Returns (q1, v1, f1, J), J = d force/d q on the implicit modes at ``q1_implicit``.  f1 is the
        force evaluated there, where the Newton step hands on its linearisation about the last
        iterate; the two agree to the Newton tolerance.
        """
        _, base_q, base_v = self._explicit_part(term, coeffs, t0, dt, q0, v0, load_fn, args, state)
        sub = term.nonlinear_modes
        t1 = t0 + dt
        if sub is None:
            f_sub, jac = term.force_and_jacobian(t1, q1_implicit, args)
        else:
            f_sub, jac = term.nonlinear_force_and_jacobian(t1, q1_implicit, args)
        q1 = with_implicit_rows(q1_implicit, base_q, sub)
        f1 = materialize(with_implicit_rows(f_sub, jnp.zeros_like(q0), sub))
        jac = materialize(jac)
        return q1, base_v + coeffs[2][..., 1] * f1, f1, jac

    def step_with_load(self, term, coeffs, t0, dt, q0, v0, load_fn, args, state=None, with_jacobian=False):
        """As the base class; ``with_jacobian=True`` also returns d force/d q on the implicit modes at the
        last Newton point (within the convergence tolerance of q1), for a reverse pass (see DiscreteAdjoint)."""
        g1 = coeffs[2]
        t1 = t0 + dt
        batch = q0.shape[1:]
        f0, base_q, base_v = self._explicit_part(term, coeffs, t0, dt, q0, v0, load_fn, args, state)
        if term.is_linear:
            stats = StepStats(jnp.zeros(batch, jnp.int32), jnp.ones(batch, bool), jnp.zeros(batch, q0.dtype))
            return (base_q, base_v, stats, None) + ((None,) if with_jacobian else ())

        # Only the modes the force acts on are implicit unknowns; the others are
        # already final in base_q (their force is zero by the term's contract).
        sub = term.nonlinear_modes
        n = q0.shape[0] if sub is None else len(sub)
        eye = jnp.eye(n, dtype=q0.dtype).reshape((n, n) + (1,) * len(batch))
        g1q = g1[..., 0]
        # A tolerance below the working precision could never be met (float32 runs).
        rtol = max(self.rtol, 8 * float(jnp.finfo(q0.dtype).eps))

        def part(x):
            return implicit_rows(x, sub)

        # The force and Jacobian are materialised: each feeds several row-wise consumers (see materialize).
        # With a subset of implicit modes the term evaluates them from their own coordinates.
        def force(q_sub, trm, t, a):
            f = trm.force(t, q_sub, a) if sub is None else trm.nonlinear_force(t, q_sub, a)
            return materialize(f)

        def force_and_jacobian(q_sub, trm, t, a):
            if sub is None:
                f, j = trm.force_and_jacobian(t, q_sub, a)
            else:
                f, j = trm.nonlinear_force_and_jacobian(t, q_sub, a)
            return materialize(f), materialize(j)

        def newton_update(q_sub, bq, gq, f, j_force):
            """(dq, R) with R(q) = q - b - g1 f(q), dR/dq = I - g1 J_f."""
            r = q_sub - part(bq) - part(gq) * f
            # The matrix is held fixed in derivatives (-J^-1 dR/dparams): its own sensitivity multiplies
            # R, which vanishes at the solution, and differentiating the elimination w.r.t. g1 cost ~7 %
            # of a gradient run.
            return solve_small(jax.lax.stop_gradient(eye - part(gq)[:, None] * j_force), r), r

        def norm(x):
            return jnp.sqrt(jnp.sum(x * x, axis=0))

        def small(dq, q):
            return norm(dq) <= self.atol + rtol * norm(q)

        def implicit_update(q_sub, lin, p):
            # Differentiable in p = (base_q, g1q, term, t1, args) only (see solve_with_fast_path).
            bq, gq, trm, t, a = p
            j_force = lin[1]
            if with_jacobian:
                f, j_here = force_and_jacobian(q_sub, trm, t, a)
            else:
                f, j_here = force(q_sub, trm, t, a), None
            dq, r = newton_update(q_sub, bq, gq, f, j_force)
            jdq = j_force[:, 0] * dq[0]
            for i in range(1, n):  # a chain, not a reduce: XLA's CPU reduce kernels are slow at this size
                jdq = jdq + j_force[:, i] * dq[i]
            return q_sub - dq, small(dq, q_sub - dq), r, f - jdq, j_here

        # Newton on frozen inputs: no derivative flows through the iterations.
        guess = part(jax.lax.stop_gradient(base_q + g1q * f0))
        q1_sub, iterations, converged, r, f1_sub, j1 = solve_with_fast_path(
            lambda q, p: force_and_jacobian(q, *p[2:]),
            lambda q, lin, p: newton_update(q, p[0], p[1], *lin)[0],
            implicit_update, guess, (base_q, g1q, term, t1, args), small=small, max_iterations=self.max_iterations,
            batch=batch)
        q1 = with_implicit_rows(q1_sub, base_q, sub)
        f1 = with_implicit_rows(f1_sub, jnp.zeros_like(q0), sub)
        res_norm = norm(jax.lax.stop_gradient(r))
        converged = converged & jnp.all(jnp.isfinite(q1), axis=0)
        v1 = base_v + g1[..., 1] * f1
        out = (q1, v1, StepStats(iterations, converged, res_norm), f1)
        return out + ((jax.lax.stop_gradient(j1),) if with_jacobian else ())
