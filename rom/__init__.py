"""rom: what the structure is -- modal ROMs, their file formats and simulations.

Importing ``rom`` changes no setting.  An application calls :func:`rom.configure`
(the same function as :func:`integrators.configure`) once, right after its
imports and before the first computation, for float64 and one CPU device per
core::

    import rom
    rom.configure()

Pass ``dtype=jnp.float32`` to ``ModalROM`` (or call ``model.astype(jnp.float32)``)
for an explicit float32 run.  Helpers that are not user concepts (atomic file
writes ``rom._files``, the tire's smooth ramps ``rom._tire``, the flight system's
step ``rom._aircraft``, ...) stay in the private modules and may change.
"""

from integrators import configure as configure

from . import aero as aero
from . import examples as examples
from ._aircraft import PHASES as PHASES
from ._aircraft import Aircraft as Aircraft
from ._aircraft import Autopilot as Autopilot
from ._aircraft import FlightSystem as FlightSystem
from ._aircraft import Mission as Mission
from ._aircraft import MissionResult as MissionResult
from ._aircraft import TableRangeError as TableRangeError
from ._aircraft import TrimResult as TrimResult
from ._aircraft import flight_system as flight_system
from ._aircraft import fly_mission as fly_mission
from ._aircraft import hold_errors as hold_errors
from ._aircraft import isa_density as isa_density
from ._aircraft import mission_envelope as mission_envelope
from ._aircraft import static_aeroelastic as static_aeroelastic
from ._aircraft import static_aeroelastic_solution as static_aeroelastic_solution
from ._aircraft import static_deflection as static_deflection
from ._aircraft import trim as trim
from ._data import seed_data as seed_data

# Landing-gear drop impact (issue 6).
from ._drop import PAPER_DROP_CASES as PAPER_DROP_CASES
from ._drop import PAPER_MASS_SHARE as PAPER_MASS_SHARE
from ._drop import DropCase as DropCase
from ._drop import DropResult as DropResult
from ._drop import DropRig as DropRig
from ._drop import DropSettings as DropSettings
from ._drop import DropTerm as DropTerm
from ._drop import check_drop_validity as check_drop_validity
from ._drop import default_drop_params as default_drop_params
from ._drop import drop_peak_outputs as drop_peak_outputs
from ._drop import drop_term as drop_term
from ._drop import drop_test as drop_test
from ._drop import participation_from_article as participation_from_article
from ._drop import read_cases as read_cases
from ._drop import stack_cases as stack_cases
from ._drop import synthetic_gear_rom as synthetic_gear_rom
from ._extra_forces import LAWS as LAWS
from ._extra_forces import AugmentedROM as AugmentedROM
from ._extra_forces import ExtraForce as ExtraForce
from ._extra_forces import Law as Law
from ._extra_forces import get_law as get_law
from ._extra_forces import load_augmented as load_augmented
from ._extra_forces import save_augmented as save_augmented
from ._flight_compare import gust_validity as gust_validity
from ._flight_compare import mission_validity as mission_validity
from ._flight_compare import rigid_vs_flexible as rigid_vs_flexible
from ._flight_plots import plot_flight_state as plot_flight_state
from ._flight_plots import plot_gust_envelope as plot_gust_envelope
from ._flight_plots import plot_rigid_vs_flexible as plot_rigid_vs_flexible
from ._flight_plots import plot_wing_loads as plot_wing_loads
from ._frf import KINDS as _FRF_KINDS
from ._frf import FRFData as FRFData
from ._frf import load_frf_npz as load_frf_npz
from ._frf import save_frf_npz as save_frf_npz
from ._gust import GustCase as GustCase
from ._gust import GustSetup as GustSetup
from ._gust import OneMinusCosineGust as OneMinusCosineGust
from ._gust import design_gust_velocity as design_gust_velocity
from ._gust import flight_profile_alleviation as flight_profile_alleviation
from ._gust import gust_cases as gust_cases
from ._gust import gust_peak_outputs as gust_peak_outputs
from ._gust import gust_response as gust_response
from ._gust import gust_sweep as gust_sweep
from ._gust import reference_gust_velocity_eas as reference_gust_velocity_eas
from ._io import Recording as Recording
from ._io import load_model as load_model
from ._io import model_from_dict as model_from_dict
from ._io import model_to_dict as model_to_dict
from ._io import read_recording as read_recording
from ._io import save_model as save_model
from ._io import write_recording as write_recording
from ._model import ModalROM as ModalROM
from ._polynomial import is_conservative as is_conservative
from ._polynomial import monomial_indices as monomial_indices
from ._polynomial import n_cubic as n_cubic
from ._polynomial import n_quadratic as n_quadratic
from ._polynomial import n_quartic as n_quartic
from ._polynomial import polynomial_potential as polynomial_potential
from ._simulate import Response as Response
from ._simulate import ROMTerm as ROMTerm
from ._simulate import simulate as simulate
from ._simulate import simulate_many as simulate_many

# Documented stand-in linear ROMs of the seed structures (synthetic; the papers publish no mode shapes).
from ._standins import FLIGHT_DOFS as FLIGHT_DOFS
from ._standins import GEAR_DOFS as GEAR_DOFS
from ._standins import gear_vertical_basis as gear_vertical_basis
from ._standins import landing_gear_stand_in as landing_gear_stand_in
from ._standins import wing_load_distribution as wing_load_distribution
from ._standins import wing_stand_in as wing_stand_in
from ._tire import Tire as Tire
from ._validity import check_validity as check_validity
from ._validity import drop_validity as drop_validity
from ._validity import equilibrium_along_path as equilibrium_along_path
from ._validity import validity_verdict as validity_verdict

FRF_KINDS = _FRF_KINDS
"""The FRF kinds ``FRFData`` accepts (receptance, mobility, accelerance)."""

# The public names (what the API reference documents).
__all__ = [
    "aero",
    "Aircraft",
    "AugmentedROM",
    "Autopilot",
    "check_drop_validity",
    "check_validity",
    "configure",
    "default_drop_params",
    "design_gust_velocity",
    "drop_peak_outputs",
    "drop_term",
    "drop_test",
    "drop_validity",
    "DropCase",
    "DropResult",
    "DropRig",
    "DropSettings",
    "DropTerm",
    "equilibrium_along_path",
    "examples",
    "ExtraForce",
    "FLIGHT_DOFS",
    "flight_profile_alleviation",
    "flight_system",
    "FlightSystem",
    "fly_mission",
    "FRF_KINDS",
    "FRFData",
    "GEAR_DOFS",
    "gear_vertical_basis",
    "get_law",
    "gust_cases",
    "gust_peak_outputs",
    "gust_response",
    "gust_sweep",
    "gust_validity",
    "GustCase",
    "GustSetup",
    "hold_errors",
    "is_conservative",
    "isa_density",
    "landing_gear_stand_in",
    "Law",
    "LAWS",
    "load_augmented",
    "load_frf_npz",
    "load_model",
    "Mission",
    "mission_envelope",
    "mission_validity",
    "MissionResult",
    "ModalROM",
    "model_from_dict",
    "model_to_dict",
    "monomial_indices",
    "n_cubic",
    "n_quadratic",
    "n_quartic",
    "OneMinusCosineGust",
    "PAPER_DROP_CASES",
    "PAPER_MASS_SHARE",
    "participation_from_article",
    "PHASES",
    "plot_flight_state",
    "plot_gust_envelope",
    "plot_rigid_vs_flexible",
    "plot_wing_loads",
    "polynomial_potential",
    "read_cases",
    "read_recording",
    "Recording",
    "reference_gust_velocity_eas",
    "rigid_vs_flexible",
    "Response",
    "ROMTerm",
    "save_augmented",
    "save_frf_npz",
    "save_model",
    "seed_data",
    "simulate",
    "simulate_many",
    "stack_cases",
    "static_aeroelastic",
    "static_aeroelastic_solution",
    "static_deflection",
    "synthetic_gear_rom",
    "TableRangeError",
    "Tire",
    "trim",
    "TrimResult",
    "validity_verdict",
    "wing_load_distribution",
    "wing_stand_in",
    "write_recording",
]
