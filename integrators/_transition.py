"""Per-mode exact propagators of q'' + 2 zeta omega q' + omega^2 q = n(t).

Every mode is an independent 2x2 block of the first-order system z' = D z + e2 n
(z = [q, q'], D = [[0, 1], [-omega^2, -2 zeta omega]]), so all matrices of the
transition-matrix scheme are stored per mode with shape (..., 2, 2) or (..., 2).

* :func:`transition_matrix` is Theta0(dt) = expm(D dt) in the closed form of the
  landing-gear seed, eqs. 27-29.
* :func:`forcing_columns` returns dt * phi_k(dt D) e2 for k = 1..n, the exact
  response to polynomial forcing.  Eq. 26 writes Gamma0 and Gamma1 with D^-1 and
  differences such as Theta0 - I, which lose digits like 1 - cos(omega dt) when
  omega dt is small; here they come from the exponential of an augmented matrix
  (Saad 1992; Al-Mohy & Higham 2011), which never forms those differences and
  stays accurate in float32 at tiny steps.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
from jaxtyping import Array, Float


def system_matrix(omega: Float[Array, "*m"], zeta: Float[Array, "*m"]) -> Float[Array, "*m 2 2"]:
    """D of seed eq. 24 per mode."""
    zero = jnp.zeros_like(omega)
    one = jnp.ones_like(omega)
    row0 = jnp.stack([zero, one], axis=-1)
    row1 = jnp.stack([-(omega**2), -2.0 * zeta * omega], axis=-1)
    return jnp.stack([row0, row1], axis=-2)


def transition_matrix(omega, zeta, dt) -> Float[Array, "*m 2 2"]:
    """Theta0(dt) from the closed-form g, h, h-dot (seed eqs. 27-29), 0 <= zeta < 1."""
    omega_d = omega * jnp.sqrt(1.0 - zeta**2)
    decay = jnp.exp(-zeta * omega * dt)
    c = jnp.cos(omega_d * dt)
    s = jnp.sin(omega_d * dt)
    ratio = zeta * omega / omega_d
    minus_g_w2 = decay * (c + ratio * s)  # -g(t) omega^2
    h = decay * s / omega_d
    h_dot = decay * (c - ratio * s)
    row0 = jnp.stack([minus_g_w2, h], axis=-1)
    row1 = jnp.stack([-h * omega**2, h_dot], axis=-1)
    return jnp.stack([row0, row1], axis=-2)


def forcing_columns(omega, zeta, dt, n: int) -> Float[Array, "*m 2 {n}"]:
    """Columns dt * phi_k(dt D) e2, k = 1..n, computed stably.

    The response of z' = D z + e2 n(t) over one step to n(t0 + s) = sum_k c_k s^(k-1)/(k-1)!
    is sum_k dt^(k-1) c_k * column_k.  Gamma1 e2 = column_2 and Gamma0 e2 =
    column_1 - column_2 (eq. 26 for loads linear over the step).
    """
    omega = jnp.asarray(omega)
    zeta = jnp.asarray(zeta)
    dt = jnp.asarray(dt, dtype=omega.dtype)
    shape = jnp.broadcast_shapes(omega.shape, zeta.shape, dt.shape)
    omega, zeta, dt = (jnp.broadcast_to(x, shape) for x in (omega, zeta, dt))
    size = 2 + n
    # Balance the block first (q scaled by omega): D' = [[0, w], [-w, -2 zeta w]].
    # Unbalanced, the entries 1 and omega^2 differ by up to 1e8 and the squaring
    # phase of expm loses most float32 digits.
    balanced = jnp.stack(
        [
            jnp.stack([jnp.zeros_like(omega), omega], axis=-1),
            jnp.stack([-omega, -2.0 * zeta * omega], axis=-1),
        ],
        axis=-2,
    )
    aug = jnp.zeros(shape + (size, size), dtype=omega.dtype)
    aug = aug.at[..., :2, :2].set(balanced * dt[..., None, None])
    aug = aug.at[..., 1, 2].set(dt)
    for k in range(2, size - 1):
        aug = aug.at[..., k, k + 1].set(1.0)
    flat = aug.reshape((-1, size, size))
    expo = jax.vmap(jsl.expm)(flat).reshape(shape + (size, size))
    cols = expo[..., :2, 2:]
    return cols.at[..., 0, :].divide(omega[..., None])


def gamma_matrices_eq26(omega, zeta, dt):
    """Gamma0, Gamma1 exactly as printed in eq. 26 (for cross-checks only: not stable)."""
    theta = transition_matrix(omega, zeta, dt)
    d = system_matrix(omega, zeta)
    d_inv = jnp.linalg.inv(d)
    eye = jnp.eye(2, dtype=theta.dtype)
    lmat = (theta - eye) @ d_inv
    gamma0 = (theta - lmat / dt) @ d_inv
    gamma1 = (lmat / dt - eye) @ d_inv
    return gamma0, gamma1
