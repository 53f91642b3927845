"""Tire of the landing-gear drop model (seed 000 section 3.4, Table 3).

Normal force (seed eq. 20), penetration formulation of Mitschke & Wallentowitz:

    F_n = K tau + C dtau/dt      while the tire is in contact,

made unilateral: F_n = max(0, K tau+ + C dtau/dt * [tau > 0]) with tau+ = max(tau, 0).
So there is no force while tau <= 0 and the ground never pulls (when the
damping term would make K tau + C dtau/dt negative during rebound, the tire
separates and F_n = 0).

Lateral force (seed eq. 21): F_lat = C_lat * theta with the slip angle theta
(degrees) between the wheel velocity and its rolling direction.  On the drop
rig there is no forward speed, so the textbook slip angle atan(v_lat / v_long)
is undefined; it is regularised as theta = atan(v_lat / sqrt(v_long^2 + v_ref^2))
(v_ref = ``slip_velocity_ref``), which reduces to the usual slip angle when
|v_long| >> v_ref and to a lateral scrub damper C_lat * v_lat / v_ref (rad->deg)
on the rig.  The lateral force can never exceed Coulomb friction: it is
saturated smoothly as mu F_n tanh(C_lat theta / (mu F_n)) and vanishes without
contact.  The force opposes the lateral sliding velocity.

Smooth surrogate (for gradients through contact onset/separation): with
``smoothing`` = delta > 0 (metres of penetration) the two ramps max(0, x) are
replaced by the C1 ramp  r(x) = 0 (x <= 0), x^2 / (2 d) (0 < x < d), x - d/2
(x >= d), and the gate [tau > 0] by its derivative clip(tau / delta, 0, 1).
The surrogate is still exactly zero for tau <= 0 and never negative; it
differs from the exact law by at most K delta (each ramp shifts by half its width).
``smoothing = 0`` (default) is the exact law; gradients of the exact law exist
almost everywhere and are what the tests check against finite differences.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._data import seed_data

DEG = 180.0 / np.pi


def smooth_ramp(x, width):
    """C1 ramp: 0 for x <= 0, x^2/(2 width) up to width, then x - width/2 (width > 0)."""
    w = jnp.maximum(width, 1e-300)
    quad = 0.5 * jnp.clip(x, 0.0, None) ** 2 / w
    return jnp.where(x <= 0, 0.0, jnp.where(x < w, quad, x - 0.5 * w))


def ramp(x, width: ArrayLike = 0.0):
    """max(0, x), or the C1 :func:`smooth_ramp` when ``width`` > 0 (traceable, NaN-free gradients)."""
    width = jnp.asarray(width)
    on = width > 0
    safe = jnp.where(on, width, 1.0)  # keeps d/dwidth finite where the exact branch is taken
    return jnp.where(on, smooth_ramp(x, safe), jnp.maximum(x, 0.0))


def gate(x, width: ArrayLike = 0.0):
    """[x > 0], or clip(x / width, 0, 1) when ``width`` > 0."""
    width = jnp.asarray(width)
    on = width > 0
    safe = jnp.where(on, width, 1.0)
    exact = (x > 0).astype(jnp.result_type(x, float))
    return jnp.where(on, jnp.clip(x / safe, 0.0, 1.0), exact)


class Tire(eqx.Module):
    """Tire and wheel of the gear (SI units; Table 3 of seed 000 by default: :meth:`paper`).

    Attributes:
        vertical_stiffness: K, N/m.
        vertical_damping: C, N s/m.
        lateral_stiffness_per_deg: C_lat, N per degree of slip angle.
        mass: wheel + tire mass at the wheel junction, kg.
        inertia_xx: I_xx = I_yy, kg m^2 (enters if the model has wheel:rx / wheel:ry).
        inertia_zz: I_zz, kg m^2 (enters if the model has wheel:rz).
        radius, width: m (geometry; for reports).
        friction: Coulomb limit mu of the lateral force (|F_lat| <= mu F_n).
        slip_velocity_ref: v_ref, m/s, regularisation of the slip angle at zero forward speed.
        smoothing: delta, m; 0 = exact unilateral law, > 0 = C1 surrogate (module docstring).
    """

    vertical_stiffness: Float[Array, ""]
    vertical_damping: Float[Array, ""]
    lateral_stiffness_per_deg: Float[Array, ""]
    mass: Float[Array, ""]
    inertia_xx: Float[Array, ""]
    inertia_zz: Float[Array, ""]
    radius: Float[Array, ""]
    width: Float[Array, ""]
    friction: Float[Array, ""]
    slip_velocity_ref: Float[Array, ""]
    smoothing: Float[Array, ""]

    def __init__(self, vertical_stiffness=75000.0, vertical_damping=175.0, lateral_stiffness_per_deg=166.55,
                 mass=1.5, inertia_xx=3.45e-3, inertia_zz=5.62e-3, radius=0.1, width=0.075, friction=0.8,
                 slip_velocity_ref=1.0, smoothing=0.0):
        values = dict(vertical_stiffness=vertical_stiffness, vertical_damping=vertical_damping,
                      lateral_stiffness_per_deg=lateral_stiffness_per_deg, mass=mass, inertia_xx=inertia_xx,
                      inertia_zz=inertia_zz, radius=radius, width=width, friction=friction,
                      slip_velocity_ref=slip_velocity_ref, smoothing=smoothing)
        for name, v in values.items():
            if isinstance(v, (int, float, np.floating, np.integer)):
                if not np.isfinite(v) or v < 0:
                    raise ValueError(f"Tire {name} must be a finite number >= 0, got {v!r}")
            setattr(self, name, jnp.asarray(v, jnp.float64) if isinstance(v, (int, float)) else v)
        if isinstance(slip_velocity_ref, (int, float)) and slip_velocity_ref <= 0:
            raise ValueError(f"Tire slip_velocity_ref must be > 0 m/s, got {slip_velocity_ref!r}")

    @classmethod
    def paper(cls, **overrides) -> "Tire":
        """Table 3 of seed 000 (measured tire of the composite gear)."""
        t = seed_data("landing_gear")["tire"]
        kw = dict(vertical_stiffness=float(t["vertical_stiffness_n_per_m"]),
                  vertical_damping=float(t["damping_n_s_per_m"]),
                  lateral_stiffness_per_deg=float(t["lateral_stiffness_n_per_deg"]),
                  mass=float(t["mass_kg"]), inertia_xx=float(t["ixx_iyy_kg_m2"]),
                  inertia_zz=float(t["izz_kg_m2"]), radius=float(t["radius_m"]), width=float(t["width_m"]))
        kw.update(overrides)
        return cls(**kw)

    # -- forces -------------------------------------------------------------
    def normal_force(self, penetration, penetration_rate):
        """Unilateral F_n >= 0 (N) from tau (m, > 0 in contact) and dtau/dt (m/s)."""
        d = self.smoothing
        elastic = self.vertical_stiffness * ramp(penetration, d)
        viscous = self.vertical_damping * penetration_rate * gate(penetration, d)
        # The outer ramp's width in force units: K delta (the same delta in metres).
        return ramp(elastic + viscous, self.vertical_stiffness * d)

    def touchdown_force(self, penetration_rate):
        """F_n at the instant of touchdown (tau = 0+, entering at ``penetration_rate`` > 0).

        The right limit of :meth:`normal_force`: the exact law's damper acts at once
        (C dtau/dt), the smooth surrogate starts from zero.  A time step that starts at
        touchdown needs this value, not F_n(0) = 0: treating the jump as a ramp over
        the first step makes the whole response first-order accurate in dt.
        """
        exact = jnp.maximum(self.vertical_damping * penetration_rate, 0.0)
        return jnp.where(self.smoothing > 0, jnp.zeros_like(exact), exact)

    def normal_force_partials(self, penetration, penetration_rate):
        """(dF_n/dtau, dF_n/dtau_dot) of :meth:`normal_force`, in closed form (for Newton Jacobians).

        Written with the ramp's width w (w -> 0 gives the exact law: ramp' = gate =
        [x > 0]); meant for frozen (stop-gradient) Jacobians, not to be differentiated.
        """
        k, c = self.vertical_stiffness, self.vertical_damping
        w = jnp.maximum(self.smoothing, 1e-300)
        gate_tau = jnp.clip(penetration / w, 0.0, 1.0)  # = ramp'(tau) = gate(tau)
        gate_slope = jnp.where((penetration > 0) & (penetration < w), 1.0 / w, 0.0)
        raw = k * ramp(penetration, self.smoothing) + c * penetration_rate * gate_tau
        outer = jnp.clip(raw / jnp.maximum(k * w, 1e-300), 0.0, 1.0)
        return outer * (k * gate_tau + c * penetration_rate * gate_slope), outer * c * gate_tau

    def slip_angle_deg(self, lateral_velocity, longitudinal_velocity):
        """Regularised slip angle in degrees (module docstring)."""
        v_long = jnp.sqrt(longitudinal_velocity**2 + self.slip_velocity_ref**2)
        return DEG * jnp.arctan(lateral_velocity / v_long)

    def lateral_force(self, lateral_velocity, longitudinal_velocity, normal_force):
        """F_lat (N) on the wheel along the lateral axis, opposing the lateral velocity."""
        raw = self.lateral_stiffness_per_deg * self.slip_angle_deg(lateral_velocity, longitudinal_velocity)
        limit = self.friction * normal_force
        safe = jnp.where(limit > 0, limit, 1.0)
        return -jnp.where(limit > 0, safe * jnp.tanh(raw / safe), 0.0)

    def static_deflection(self, load):
        """Tire deflection (m) under a static load (N): load / K."""
        return load / self.vertical_stiffness
