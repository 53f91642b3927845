"""Fourth-order exponential Runge-Kutta (Cox & Matthews 2002) on the modal blocks.

Same family as the papers' scheme: the linear part is propagated exactly by the
per-mode exponential, so high modes impose no step limit; the state-dependent
force and the load enter through the phi-functions dt * phi_k(dt D) e2.
Explicit: no Newton iterations.  Order 4 in dt for smooth forces.  Also steps
:class:`integrators.AbstractStateTerm` (velocity-dependent forces, internal states).
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp

from .._term import AbstractStateTerm
from .._transition import forcing_columns, transition_matrix
from ._base import AbstractModalSolver, StepStats, expand_modes


class ETDRK4(AbstractModalSolver):
    """Exponential time differencing RK4 (Cox-Matthews), order 4."""

    order: ClassVar[int] = 4
    name: ClassVar[str] = "etdrk4"
    steps_state_terms: ClassVar[bool] = True

    def init(self, term, dt, batch_ndim: int = 0):
        return cox_matthews_coefficients(term.omega, term.zeta, dt, batch_ndim)

    def step_with_load(self, term, coeffs, t0, dt, q0, v0, load_fn, args, state=None):
        """One step; for an :class:`AbstractStateTerm` ``state`` is its internal state z (returned at the end)."""
        stateful = isinstance(term, AbstractStateTerm)
        if stateful:
            rhs = term.rhs
        else:  # a modal term is the state term n = p + force(t, q) without internal states

            def rhs(t, q, v, z, p, args):
                return p + term.force(t, q, args), z

        if state is None:  # no internal states handed over: a state term starts them at zero
            state = jnp.zeros(((term.n_internal if stateful else 0),) + q0.shape[1:], q0.dtype)

        loads = (load_fn(t0), load_fn(t0 + 0.5 * dt))  # (each stage time's load once: a load_fn may be costly)
        loads = (*loads, loads[1], load_fn(t0 + dt))

        def stage_rhs(stage, t, q, v, z, _previous):
            n, r = rhs(t, q, v, z, loads[stage], args)
            return n, r, None

        q1, v1, z1, _ = cox_matthews_step(coeffs, t0, dt, q0, v0, state, stage_rhs)
        batch = q0.shape[1:]
        ok = jnp.all(jnp.isfinite(q1), axis=0) & jnp.all(jnp.isfinite(z1), axis=0)
        return q1, v1, StepStats(jnp.zeros(batch, jnp.int32), ok, jnp.zeros(batch, q0.dtype)), z1 if stateful else None


def cox_matthews_step(coeffs, t0, dt, q0, v0, z0, rhs, first=None):
    """The Cox-Matthews stages of one step from (q0, v0, z0): (q1, v1, z1, extras of the four stages).

    ``rhs(stage, t, q, v, z, previous) -> (n, r, extra)`` gives the modal right-hand side n and the
    rates r of the first-order states z at stage 0..3 (at t0, t0 + dt/2 twice, t0 + dt); ``previous``
    is the extra of the stage before (None at the first), e.g. a guess for a solve the stage makes.
    ``first``: the first stage's (n, r, extra) when it is known already (the end of the step before).
    z has no linear part: its coefficients are the e2 column's limit for omega, zeta -> 0 (dt/2;
    dt/6, dt/3, dt/6), with which the stages are the classical RK4 stages.
    """
    full, half, c_half, b1, b2, b4 = coeffs
    t_mid = t0 + 0.5 * dt
    zc, zb1, zb2, zb4 = 0.5 * dt, dt / 6.0, dt / 3.0, dt / 6.0

    def prop(mat, q, v):
        return mat[..., 0, 0] * q + mat[..., 0, 1] * v, mat[..., 1, 0] * q + mat[..., 1, 1] * v

    n_u, r_u, e_u = rhs(0, t0, q0, v0, z0, None) if first is None else first
    hq, hv = prop(half, q0, v0)
    aq, av, az = hq + c_half[..., 0] * n_u, hv + c_half[..., 1] * n_u, z0 + zc * r_u
    n_a, r_a, e_a = rhs(1, t_mid, aq, av, az, e_u)
    bq, bv, bz = hq + c_half[..., 0] * n_a, hv + c_half[..., 1] * n_a, z0 + zc * r_a
    n_b, r_b, e_b = rhs(2, t_mid, bq, bv, bz, e_a)
    haq, hav = prop(half, aq, av)
    w = 2.0 * n_b - n_u
    cq, cv, cz = haq + c_half[..., 0] * w, hav + c_half[..., 1] * w, az + zc * (2.0 * r_b - r_u)
    n_c, r_c, e_c = rhs(3, t0 + dt, cq, cv, cz, e_b)
    fq, fv = prop(full, q0, v0)
    n_ab = n_a + n_b
    q1 = fq + b1[..., 0] * n_u + b2[..., 0] * n_ab + b4[..., 0] * n_c
    v1 = fv + b1[..., 1] * n_u + b2[..., 1] * n_ab + b4[..., 1] * n_c
    z1 = z0 + zb1 * r_u + zb2 * (r_a + r_b) + zb4 * r_c
    return q1, v1, z1, (e_u, e_a, e_b, e_c)


def cox_matthews_coefficients(omega, zeta, dt, batch_ndim: int = 0):
    """The step's per-mode coefficients: the exponentials over dt and dt/2 and the phi-function columns."""
    omega = expand_modes(omega, batch_ndim)
    zeta = expand_modes(zeta, batch_ndim)
    full = transition_matrix(omega, zeta, dt)
    half = transition_matrix(omega, zeta, dt / 2)
    c_half = forcing_columns(omega, zeta, dt / 2, 1)[..., 0]  # (dt/2) phi1(dt D/2) e2
    c = forcing_columns(omega, zeta, dt, 3)  # dt phi_k(dt D) e2
    phi1, phi2, phi3 = c[..., 0], c[..., 1], c[..., 2]
    b1 = phi1 - 3.0 * phi2 + 4.0 * phi3
    b2 = 2.0 * phi2 - 4.0 * phi3
    b4 = 4.0 * phi3 - phi2
    return full, half, c_half, b1, b2, b4
