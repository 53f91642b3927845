"""Documented STAND-IN linear ROMs of the two seed structures (the papers publish no mode shapes).

Pure structure (no identification): built from the seeds' published numbers only, and labelled as
synthetic stand-ins in their ``meta["source"]``.  The static-identification studies
(``identification.landing_gear_table_test``, ``identification.identify_gear_table2``, ...) and the
``python -m rom reproduce`` static stage use them when neither the modal-identification stage nor the
virtual articles supply a linear part.

* landing gear: modes 1-4 of seed 000 Table 1 (34.09, 78.52, 84.0, 137.81 Hz) at ``wheel:z``/``wheel:y``.
  The vertical static compliance at the wheel is the small-load slope of a cubic fit x(F) to Table 2
  (0.02456 mm/N), split over the modes 95 % / 1 % / 0 % / 4 %; the lateral row is made up.
* wing: modes 1-4 of seed 001 Table 2 (30.03, 93.24, 104.23, 121.06 Hz) as first flap bending, in-plane
  bending, second flap bending, first torsion of a uniform Euler-Bernoulli cantilever; ``tip:z``,
  ``tip:ry``, ``area1:z``..``area6:z`` at the six equal span stations of Fig. 9; the load share of each
  area is proportional to the local chord (600 -> 270 mm); the scale makes the tip compliance equal the
  small-load slope of Table 3.
"""

from __future__ import annotations

import numpy as np

from ._data import seed_data
from ._model import ModalROM

GEAR_DOFS = ("wheel:z", "wheel:y")
"""The landing gear's measured DOFs: the wheel junction, vertical and lateral (gear axes, z up)."""
WING_AREAS = tuple(f"area{k}:z" for k in range(1, 7))
"""The six load areas of the wing's static test (seed 001 Fig. 9), vertical."""
WING_DOFS = ("tip:z", "tip:ry") + WING_AREAS
"""The wing stand-in's DOFs."""
FLIGHT_DOFS = ("tip:z",) + WING_AREAS
"""What the flight coupling reads and loads (the modal test has no rotations)."""
WING_MODES = 4
"""Modes 1-4 of seed 001 Table 2, those the virtual wing article is calibrated to."""
STAND_IN = "synthetic stand-in"
"""The label every stand-in carries in its ``meta["source"]``."""


def small_load_compliance(name: str) -> float:
    """Slope at zero load (m/N) of a cubic fit x = c1 F + c2 F^2 + c3 F^3 to the published static table of
    ``name`` (``"landing_gear"``: seed 000 Table 2; ``"composite_wing"``: seed 001 Table 3)."""
    d = seed_data(name)["static_test"]
    f = np.asarray(d["load_n"], float)
    x = np.asarray(d["displacement_mm"], float) * 1e-3
    coef = np.linalg.lstsq(np.stack([f, f**2, f**3], 1), x, rcond=None)[0]
    return float(coef[0])


def landing_gear_stand_in(n_modes: int = 4) -> ModalROM:
    """STAND-IN linear ROM of the landing gear: modes 1..``n_modes`` (at most 4) of seed 000 Table 1 at
    :data:`GEAR_DOFS`, the wheel:z shape scaled to Table 2's small-load compliance (see the module docstring).

    The kept modes carry the whole compliance (the shares are renormalised); damping 2 %."""
    if not isinstance(n_modes, (int, np.integer)) or not 1 <= n_modes <= 4:
        raise ValueError(f"n_modes must be an integer from 1 to 4, got {n_modes!r}")
    f_hz = np.asarray(seed_data("landing_gear")["modal_test"]["frequency_hz"][:4], float)
    omega = 2 * np.pi * f_hz
    share = np.array([0.95, 0.01, 0.0, 0.04])[:n_modes]
    share = np.pad(share / share.sum(), (0, 4 - n_modes))  # the kept modes carry the whole compliance
    phi_z = -np.sqrt(share * small_load_compliance("landing_gear")) * omega  # downward wheel motion
    phi_y = np.array([0.15, 1.0, 0.7, 0.1]) * np.abs(phi_z[0])
    phi = np.stack([phi_z, phi_y])[:, :n_modes]
    return ModalROM(omega[:n_modes], np.full(n_modes, 0.02), phi, GEAR_DOFS,
                    meta={"source": f"{STAND_IN}: seed 000 Table 1 frequencies, wheel:z shape from the "
                                    "Table 2 small-load compliance (no published mode shapes)"})


def _cantilever_mode(beta, xi):
    sigma = (np.cosh(beta) - np.cos(beta)) / (np.sinh(beta) + np.sin(beta))
    return np.cosh(beta * xi) - np.cos(beta * xi) - sigma * (np.sinh(beta * xi) - np.sin(beta * xi))


def wing_load_distribution() -> dict:
    """Share of the total load on each of the six areas (Fig. 9 of seed 001; not published, so a STAND-IN).

    The virtual wing article's ``rom.articles.WING_LOAD_FRACTIONS``, so the table and the article's own static
    test share one distribution."""
    from .articles import WING_LOAD_FRACTIONS

    return {d: float(f) for d, f in zip(WING_AREAS, WING_LOAD_FRACTIONS)}


def wing_stand_in(n_modes: int = 4) -> ModalROM:
    """STAND-IN linear ROM of the composite wing at :data:`WING_DOFS` (see the module docstring)."""
    f_hz = np.asarray(seed_data("composite_wing")["modal_test"]["frequency_hz"][:4], float)
    omega = 2 * np.pi * f_hz
    xi = (np.arange(6) + 0.5) / 6
    bend1, bend2 = _cantilever_mode(1.8751, xi), _cantilever_mode(4.6941, xi)
    tip1, tip2 = _cantilever_mode(1.8751, 1.0), _cantilever_mode(4.6941, 1.0)
    # columns: flap 1, in-plane bending (no z), flap 2, torsion (twist at the tip, small z from chord offsets)
    z_areas = np.stack([bend1, np.zeros(6), bend2, 0.05 * np.sin(np.pi * xi / 2)], 1)
    z_tip = np.array([tip1, 0.0, tip2, 0.05])
    ry_tip = np.array([0.0, 0.0, 0.0, 1.0 / 0.2])  # torsion: ~5 rad per unit z at a 0.2 m chord offset
    share = np.array(list(wing_load_distribution().values()))
    compliance = float(np.sum(z_tip * (share @ z_areas) / omega**2))
    scale = np.sqrt(small_load_compliance("composite_wing") / compliance)  # 1/sqrt(kg): mass normalisation
    phi = scale * np.vstack([z_tip, ry_tip, z_areas])
    return ModalROM(omega[:n_modes], np.full(n_modes, 0.02), phi[:, :n_modes], WING_DOFS,
                    meta={"source": f"{STAND_IN}: seed 001 Table 2 frequencies, cantilever-beam shapes scaled "
                                    "to the Table 3 small-load tip compliance (no published mode shapes)"})


def first_modes(model: ModalROM, dofs, n_modes: int, meta: dict) -> ModalROM:
    """Modes 1..``n_modes`` (by frequency) of ``model`` at ``dofs``, with ``meta``."""
    order = np.argsort(np.asarray(model.omega))[:n_modes]
    rows = [model.dof_index(d) for d in dofs]
    return ModalROM(np.asarray(model.omega)[order], np.asarray(model.zeta)[order],
                    np.asarray(model.phi)[np.ix_(np.asarray(rows), order)], dofs, meta=meta)


def gear_vertical_basis(lin: ModalROM, dof: str = "wheel:z", rtol: float = 1e-6) -> ModalROM:
    """The modes of the gear's linear ROM that move the wheel vertically (|phi| at ``dof`` above ``rtol`` of the
    largest): the in-plane modes, which a vertical static test and a vertical drop load.  The others (the
    out-of-plane modes of the bow, zero at wheel:z) are neither identified by Table 2 nor loaded by a drop at
    the rig's attitudes; leaving them out keeps the drop's polynomial small.  ``meta`` records the kept
    modes (1-based) as ``modes_of_the_modal_test``."""
    phi = np.asarray(lin.phi)[lin.dof_index(dof)]
    keep = np.flatnonzero(np.abs(phi) > rtol * np.max(np.abs(phi)))
    return ModalROM(np.asarray(lin.omega)[keep], np.asarray(lin.zeta)[keep], np.asarray(lin.phi)[:, keep],
                    lin.dofs, meta=dict(lin.meta, modes_of_the_modal_test=[int(k) + 1 for k in keep]))
