"""Fourth-order exponential Runge-Kutta (Cox & Matthews 2002) on the modal blocks.

Same family as the papers' scheme: the linear part is propagated exactly by the
per-mode exponential, so high modes impose no step limit; the state-dependent
force and the load enter through the phi-functions dt * phi_k(dt D) e2.
Explicit: no Newton iterations.  Order 4 in dt for smooth forces.
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp

from .._transition import forcing_columns, transition_matrix
from ._base import AbstractModalSolver, StepStats, expand_modes


class ETDRK4(AbstractModalSolver):
    """Exponential time differencing RK4 (Cox-Matthews), order 4."""

    order: ClassVar[int] = 4
    name: ClassVar[str] = "etdrk4"

    def init(self, term, dt, batch_ndim: int = 0):
        omega = expand_modes(term.omega, batch_ndim)
        zeta = expand_modes(term.zeta, batch_ndim)
        full = transition_matrix(omega, zeta, dt)
        half = transition_matrix(omega, zeta, dt / 2)
        c_half = forcing_columns(omega, zeta, dt / 2, 1)[..., 0]  # (dt/2) phi1(dt D/2) e2
        c = forcing_columns(omega, zeta, dt, 3)  # dt phi_k(dt D) e2
        phi1, phi2, phi3 = c[..., 0], c[..., 1], c[..., 2]
        b1 = phi1 - 3.0 * phi2 + 4.0 * phi3
        b2 = 2.0 * phi2 - 4.0 * phi3
        b4 = 4.0 * phi3 - phi2
        return full, half, c_half, b1, b2, b4

    def step_with_load(self, term, coeffs, t0, dt, q0, v0, load_fn, args, state=None):
        full, half, c_half, b1, b2, b4 = coeffs
        t_mid = t0 + 0.5 * dt
        p0, p_mid, p1 = load_fn(t0), load_fn(t_mid), load_fn(t0 + dt)

        def prop(mat, q, v):
            return mat[..., 0, 0] * q + mat[..., 0, 1] * v, mat[..., 1, 0] * q + mat[..., 1, 1] * v

        n_u = p0 + term.force(t0, q0, args)
        hq, hv = prop(half, q0, v0)
        aq, av = hq + c_half[..., 0] * n_u, hv + c_half[..., 1] * n_u
        n_a = p_mid + term.force(t_mid, aq, args)
        bq = hq + c_half[..., 0] * n_a
        n_b = p_mid + term.force(t_mid, bq, args)
        haq, hav = prop(half, aq, av)
        cq = haq + c_half[..., 0] * (2.0 * n_b - n_u)
        n_c = p1 + term.force(t0 + dt, cq, args)
        fq, fv = prop(full, q0, v0)
        n_ab = n_a + n_b
        q1 = fq + b1[..., 0] * n_u + b2[..., 0] * n_ab + b4[..., 0] * n_c
        v1 = fv + b1[..., 1] * n_u + b2[..., 1] * n_ab + b4[..., 1] * n_c
        batch = q0.shape[1:]
        ok = jnp.all(jnp.isfinite(q1), axis=0)
        return q1, v1, StepStats(jnp.zeros(batch, jnp.int32), ok, jnp.zeros(batch, q0.dtype)), None
