"""Aerodynamics of the composite wing: look-up tables, strip loads, load transfer to the wing ROM.

* :mod:`._interp` -- N-D multilinear table interpolation with an explicit edge
  policy (``"clamp"`` / ``"error"``; never silent extrapolation).
* :mod:`._tables` -- STAND-IN CL, CD, Cm tables of the NACA 4415 wing over
  dynamic pressure 0..200 psf and angle of attack (the seed's measured tables
  are unpublished; these are synthetic).
* :mod:`._strip` -- spanwise strips (the six static-test load areas), local
  angle of attack from twist, bending slope and plunge rate, loads on the ROM.
* :mod:`._flutter` -- aeroelastic stability: p-k flutter and divergence with Theodorsen
  unsteady strip theory on a set of bending/twist modes; the Goland wing benchmark.
* :mod:`._twist` -- elastic twist from a modal test's leading/trailing-edge sensor pairs, at the strips
  (``area<i>:ry`` rows of a wing ROM).
* :mod:`._wing_standin` -- a STAND-IN 3-mode nonlinear wing ROM from the seed's
  Tables 2-3, used when no identified wing ROM is available.
"""

from ._flutter import (
                       GOLAND,
                       GOLAND_PUBLISHED,
                       WING_ROM_TORSION_FORMS,
                       AeroelasticModes,
                       DivergenceResult,
                       FlutterResult,
                       aero_active,
                       divergence_speed,
                       flutter_figure,
                       flutter_summary,
                       generalized_aero_matrix,
                       goland_wing,
                       modes_from_nodes,
                       pk_flutter,
                       theodorsen,
                       typical_section,
                       uniform_wing_modes,
                       wing_modes_from_rom,
)
from ._interp import EDGE_POLICIES, Table, interpolate, interpolate_many
from ._strip import (
                       LOAD_DOFS,
                       N_AREAS,
                       StripLoads,
                       StripModel,
                       WingPlanform,
                       check_wing_model,
                       dof_forces,
                       local_alpha,
                       strip_loads,
                       strip_model,
)
from ._tables import (
                       ALPHA_DEG_GRID,
                       PSF_PA,
                       Q_PSF_GRID,
                       AeroTables,
                       naca4415_standin_tables,
                       section_coefficients,
                       wing_coefficients,
)
from ._twist import (
                       TWIST_DOFS,
                       pair_twist,
                       station_twist,
                       strip_divergence_pressure,
                       torsion_modes,
                       with_sensor_twist,
)
from ._wing_standin import cantilever_bending_shape, cantilever_beta, standin_wing_rom, static_test_loads

__all__ = [
    "ALPHA_DEG_GRID",
    "AeroTables",
    "AeroelasticModes",
    "DivergenceResult",
    "EDGE_POLICIES",
    "FlutterResult",
    "GOLAND",
    "GOLAND_PUBLISHED",
    "LOAD_DOFS",
    "N_AREAS",
    "PSF_PA",
    "Q_PSF_GRID",
    "StripLoads",
    "StripModel",
    "TWIST_DOFS",
    "Table",
    "WING_ROM_TORSION_FORMS",
    "WingPlanform",
    "aero_active",
    "cantilever_bending_shape",
    "cantilever_beta",
    "check_wing_model",
    "divergence_speed",
    "dof_forces",
    "flutter_figure",
    "flutter_summary",
    "generalized_aero_matrix",
    "goland_wing",
    "interpolate",
    "interpolate_many",
    "local_alpha",
    "modes_from_nodes",
    "naca4415_standin_tables",
    "pair_twist",
    "pk_flutter",
    "section_coefficients",
    "standin_wing_rom",
    "static_test_loads",
    "station_twist",
    "strip_divergence_pressure",
    "strip_loads",
    "strip_model",
    "theodorsen",
    "torsion_modes",
    "typical_section",
    "uniform_wing_modes",
    "wing_modes_from_rom",
    "wing_coefficients",
    "with_sensor_twist",
]
