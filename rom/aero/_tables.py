"""STAND-IN aerodynamic tables of the NACA 4415 composite wing (seed 001, Figs. 11-13).

The seed measured the wing's lift, drag and pitch-moment coefficients against
angle of attack at dynamic pressures 0, 25, ..., 200 psf and used them as
multi-dimensional look-up tables; the tables are NOT published.  These are
synthetic stand-ins, built so that they have the right shape and size -- they
are not measurements and must never be presented as such:

1. Section data (NACA 4415, thickness 15 %, camber 4 %): zero-lift angle -4.0 deg,
   lift slope 0.95 * 2 pi per rad, quarter-chord moment -0.095 (thin-airfoil
   theory with a thickness correction; textbook values, Abbott & von Doenhoff).
   Stall by a smooth blend (logistic in alpha) between the attached-flow line
   and flat-plate post-stall flow cl = 2 sin(a) cos(a), cd = 1.8 sin^2(a),
   cm = -0.1 - 0.4 sin(a) (Viterna-type post-stall model).
2. The dependence on dynamic pressure is through the Reynolds number at sea
   level (V = sqrt(2 qbar / rho0), Re = V c_mac / nu): the stall angle rises with
   Re (+2.2 deg per decade, about 13 deg at Re = 1e6), the profile drag falls as
   Re^-0.2 (turbulent skin friction).  qbar = 0 is evaluated at the lowest
   Reynolds number considered, Re = 2e5.  The wing's flexibility is NOT in the
   tables: it enters explicitly through the fluid-structure coupling
   (``rom.aero._strip``), so the tables are those of the rigid (jig-shape) wing.
3. Finite-wing (lifting-line) correction for the tapered planform (semi-span
   1.5 m, chords 0.60 / 0.27 m, both halves: b = 3 m, S = 1.305 m^2, AR = 6.9):
   the effective angle solves alpha_eff = alpha - CL / (pi AR e) (fixed point,
   so stall is carried into 3-D), the induced drag CL^2 / (pi AR e) is added,
   e = 0.97 for taper 0.45 (Glauert's planform factor).

Table axes: ``q_psf`` = 0, 25, ..., 200 (psf; 1 psf = 47.880 Pa) and
``alpha_deg`` from -12 to 24 deg by 1 deg; channels (CL, CD, Cm), Cm about the
quarter chord of each section.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._interp import Table, interpolate

PSF_PA = 47.88025898033584  # 1 lbf/ft^2 in Pa
RHO_SEA_LEVEL = 1.225  # kg/m^3 (ISA)
NU_SEA_LEVEL = 1.4607e-5  # m^2/s (ISA)
Q_PSF_GRID = np.arange(0.0, 201.0, 25.0)
ALPHA_DEG_GRID = np.arange(-12.0, 24.0 + 0.5, 1.0)

# NACA 4415 section (stand-in values, see module docstring)
ALPHA_ZERO_LIFT_DEG = -4.0
SECTION_LIFT_SLOPE = 0.95 * 2.0 * np.pi  # per rad
CM_QUARTER_CHORD = -0.095
PLANFORM_E = 0.97


def reynolds_number(q_pa, chord_m: float, rho: float = RHO_SEA_LEVEL, nu: float = NU_SEA_LEVEL):
    """Re at the (sea-level) speed that gives dynamic pressure ``q_pa``; floor 2e5."""
    v = np.sqrt(2.0 * np.maximum(q_pa, 0.0) / rho)
    return np.maximum(v * chord_m / nu, 2.0e5)


def section_coefficients(alpha_deg, reynolds):
    """Stand-in NACA 4415 section cl, cd, cm(c/4) with a smooth stall model (numpy)."""
    a = np.radians(alpha_deg)
    a0 = np.radians(ALPHA_ZERO_LIFT_DEG)
    log_re = np.log10(reynolds / 1.0e6)
    stall_pos = np.radians(13.0 + 2.2 * log_re)
    stall_neg = np.radians(-11.0 - 1.5 * log_re)
    width = np.radians(1.2)
    # attached-flow weight: 1 between the stall angles, 0 beyond (logistic edges)
    attached = 1.0 / (1.0 + np.exp((a - stall_pos) / width)) / (1.0 + np.exp((stall_neg - a) / width))
    cl_att = SECTION_LIFT_SLOPE * (a - a0)
    cl_sep = 2.0 * np.sin(a) * np.cos(a)
    cd0 = 0.0068 * (reynolds / 3.0e6) ** -0.2
    cd_att = cd0 + 0.0045 * (cl_att - 0.4) ** 2
    cd_sep = 0.02 + 1.8 * np.sin(a) ** 2
    cm_sep = -0.1 - 0.4 * np.sin(a)
    cl = attached * cl_att + (1 - attached) * cl_sep
    cd = attached * cd_att + (1 - attached) * cd_sep
    cm = attached * CM_QUARTER_CHORD + (1 - attached) * cm_sep
    return cl, cd, cm


def wing_coefficients(alpha_deg, reynolds, aspect_ratio: float, e: float = PLANFORM_E, iterations: int = 200):
    """Finite-wing CL, CD, Cm by the lifting-line fixed point alpha_eff = alpha - CL/(pi AR e)."""
    alpha_deg = np.asarray(alpha_deg, float)
    k = 1.0 / (np.pi * aspect_ratio * e)
    alpha_eff = alpha_deg.copy()
    for _ in range(iterations):  # damped fixed point: converges also through stall
        cl, _, _ = section_coefficients(alpha_eff, reynolds)
        alpha_eff = 0.5 * alpha_eff + 0.5 * (alpha_deg - np.degrees(k * cl))
    cl, cd, cm = section_coefficients(alpha_eff, reynolds)
    return cl, cd + k * cl**2, cm


class AeroTables(eqx.Module):
    """Wing CL, CD, Cm tables over (q_psf, alpha_deg): a :class:`Table` with 3 channels.

    ``meta`` says where the numbers come from (always ``"stand-in"`` here).
    """

    table: Table
    meta: dict = eqx.field(static=True)

    def coefficients(self, q_pa, alpha_deg):
        """(CL, CD, Cm) at dynamic pressure ``q_pa`` (Pa) and angle of attack (deg)."""
        c = interpolate(self.table, jnp.asarray(q_pa) / PSF_PA, alpha_deg)
        return c[0], c[1], c[2]

    def with_edge(self, edge) -> "AeroTables":
        return AeroTables(self.table.with_edge(edge), self.meta)

    @property
    def alpha_range_deg(self):
        a = self.table.axes[1]
        return float(a[0]), float(a[-1])


def naca4415_standin_tables(
    span_m: float = 3.0,
    area_m2: float = 1.305,
    mean_chord_m: float = 0.4521,
    q_psf=Q_PSF_GRID,
    alpha_deg=ALPHA_DEG_GRID,
    edge=("clamp", "error"),
) -> AeroTables:
    """The STAND-IN tables (module docstring) for the seed's tapered NACA 4415 wing.

    Default edge policy: dynamic pressure clamped at 200 psf (the 150 m/s leg of
    the mission flies at ~270 psf: coefficients are held at their 200 psf values,
    i.e. Reynolds effects are frozen above ~125 m/s), angle of attack "error".
    """
    q_psf = np.asarray(q_psf, float)
    alpha_deg = np.asarray(alpha_deg, float)
    ar = span_m**2 / area_m2
    vals = np.zeros((q_psf.size, alpha_deg.size, 3))
    for i, qp in enumerate(q_psf):
        re = reynolds_number(qp * PSF_PA, mean_chord_m)
        cl, cd, cm = wing_coefficients(alpha_deg, re, ar)
        vals[i] = np.stack([cl, cd, cm], axis=-1)
    meta = {
        "source": "stand-in",
        "note": "synthetic NACA 4415 wing tables (section model + stall + lifting-line), NOT the seed's measured tables",
        "aspect_ratio": ar,
        "channels": ["CL", "CD", "Cm_c/4"],
    }
    return AeroTables(Table((q_psf, alpha_deg), vals, ("q_psf", "alpha_deg"), edge), meta)
