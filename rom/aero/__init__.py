"""Aerodynamics of the composite wing: look-up tables, strip loads, load transfer to the wing ROM.

* :mod:`._interp` -- N-D multilinear table interpolation with an explicit edge
  policy (``"clamp"`` / ``"error"``; never silent extrapolation).
* :mod:`._tables` -- STAND-IN CL, CD, Cm tables of the NACA 4415 wing over
  dynamic pressure 0..200 psf and angle of attack (the seed's measured tables
  are unpublished; these are synthetic).
* :mod:`._strip` -- spanwise strips (the six static-test load areas), local
  angle of attack from twist, bending slope and plunge rate, loads on the ROM.
* :mod:`._wing_standin` -- a STAND-IN 3-mode nonlinear wing ROM from the seed's
  Tables 2-3, used when no identified wing ROM is available.
"""

from ._interp import EDGE_POLICIES, Table, interpolate, interpolate_many
from ._strip import LOAD_DOFS, N_AREAS, StripLoads, StripModel, WingPlanform, check_wing_model, dof_forces, local_alpha, strip_loads, strip_model
from ._tables import ALPHA_DEG_GRID, PSF_PA, Q_PSF_GRID, AeroTables, naca4415_standin_tables, section_coefficients, wing_coefficients
from ._wing_standin import cantilever_bending_shape, standin_wing_rom, static_test_loads

__all__ = [
    "ALPHA_DEG_GRID",
    "AeroTables",
    "EDGE_POLICIES",
    "LOAD_DOFS",
    "N_AREAS",
    "PSF_PA",
    "Q_PSF_GRID",
    "StripLoads",
    "StripModel",
    "Table",
    "WingPlanform",
    "cantilever_bending_shape",
    "check_wing_model",
    "dof_forces",
    "interpolate",
    "interpolate_many",
    "local_alpha",
    "naca4415_standin_tables",
    "section_coefficients",
    "standin_wing_rom",
    "static_test_loads",
    "strip_loads",
    "strip_model",
    "wing_coefficients",
]
