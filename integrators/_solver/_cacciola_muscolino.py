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

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.ad_checkpoint import checkpoint_name

from .._linalg import solve_small
from .._transition import forcing_columns, transition_matrix
from ._base import AbstractModalSolver, StepStats, expand_modes


class CacciolaMuscolino(AbstractModalSolver):
    """Transition-matrix step (seed eqs. 25-37); Newton on the implicit part.

    Newton stops when ||dq||_2 <= atol + rtol ||q||_2 (eq. 37 on the update) or
    after ``max_iterations``; the implicit-differentiation correction below is
    one more Newton update, so the returned q1 is accurate to about rtol^2.  The returned q1 is differentiated implicitly
    (one Newton correction with the converged Jacobian), never through the
    iterations, so reverse mode stores nothing per iteration.
    """

    rtol: float = 1e-10
    atol: float = 1e-14
    max_iterations: int = 20

    order: ClassVar[int] = 2
    name: ClassVar[str] = "cacciola-muscolino"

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

    def step_with_load(self, term, coeffs, t0, dt, q0, v0, load_fn, args):
        theta, g0, g1 = coeffs
        t1 = t0 + dt
        p0, p1 = load_fn(t0), load_fn(t1)
        n0 = p0 + term.force(t0, q0, args)
        base_q = theta[..., 0, 0] * q0 + theta[..., 0, 1] * v0 + g0[..., 0] * n0 + g1[..., 0] * p1
        base_v = theta[..., 1, 0] * q0 + theta[..., 1, 1] * v0 + g0[..., 1] * n0 + g1[..., 1] * p1
        batch = q0.shape[1:]
        if term.is_linear:
            stats = StepStats(jnp.zeros(batch, jnp.int32), jnp.ones(batch, bool), jnp.zeros(batch, q0.dtype))
            return base_q, base_v, stats

        # Only the modes the force acts on are implicit unknowns; the others are
        # already final in base_q (their force is zero by the term's contract).
        sub = term.nonlinear_modes
        idx = np.arange(q0.shape[0]) if sub is None else np.asarray(sub)
        n = idx.size
        eye = jnp.eye(n, dtype=q0.dtype).reshape((n, n) + (1,) * len(batch))
        g1q = g1[..., 0]

        def full_q(q_sub, bq):
            return q_sub if sub is None else bq.at[idx].set(q_sub)

        def residual_and_jacobian(q_sub, bq, gq, trm):
            f, j = trm.force_and_jacobian(t1, full_q(q_sub, bq), args)
            if sub is not None:
                f, j = f[idx], j[np.ix_(idx, idx)]
            return q_sub - bq[idx] - gq[idx] * f, eye - gq[idx][:, None] * j

        def residual(q_sub, bq, gq, trm):
            return q_sub - bq[idx] - gq[idx] * trm.force(t1, full_q(q_sub, bq), args)[idx]

        def norm(x):
            return jnp.sqrt(jnp.sum(x * x, axis=0))

        # Newton on frozen inputs: no derivative flows through the iterations.
        s_bq, s_gq, s_term = jax.lax.stop_gradient((base_q, g1q, term))
        guess = (s_bq + s_gq * jax.lax.stop_gradient(n0 - p0))[idx]
        # A tolerance below the working precision could never be met (float32 runs).
        rtol = max(self.rtol, 8 * float(jnp.finfo(q0.dtype).eps))

        def cond(carry):
            _, _, it, done = carry
            return jnp.any((it < self.max_iterations) & ~done)

        def body(carry):
            q, j_prev, it, done = carry
            r, j = residual_and_jacobian(q, s_bq, s_gq, s_term)
            dq = solve_small(j, r)
            active = (it < self.max_iterations) & ~done
            # cases that have converged keep their iterate (as vmap would)
            q = jnp.where(active, q - dq, q)
            j = jnp.where(active, j, j_prev)
            done = done | (active & (norm(dq) <= self.atol + rtol * norm(q)))
            return q, j, it + active.astype(jnp.int32), done

        init = (guess, jnp.broadcast_to(eye, (n, n) + batch), jnp.zeros(batch, jnp.int32), jnp.zeros(batch, bool))
        q_star, j_last, iterations, converged = jax.lax.while_loop(cond, body, init)
        q_star = checkpoint_name(q_star, "newton_solution")
        # Implicit function theorem: one Newton correction whose derivative is
        # -J^-1 dR/dparams (J from the last iteration, within the tolerance of
        # the converged one); at the solution it leaves the value unchanged.
        j_star = jax.lax.stop_gradient(j_last)
        r_star = residual(q_star, base_q, g1q, term)
        q1 = full_q(q_star - solve_small(j_star, r_star), base_q)
        res_norm = norm(jax.lax.stop_gradient(r_star))
        converged = converged & jnp.all(jnp.isfinite(q1), axis=0)
        v1 = base_v + g1[..., 1] * term.force(t1, q1, args)
        return q1, v1, StepStats(iterations, converged, res_norm)
