"""identification: how models come from data (modal tests, static tests, recordings).

Importing changes no setting; call :func:`rom.configure` first (float64, CPU devices).
Solver internals (the Levenberg-Marquardt loops, noise estimates, ...) stay in the
private modules and may change.
"""

from ._admissible import AdmissibleFit as AdmissibleFit
from ._admissible import GaussianPrior as GaussianPrior
from ._admissible import admissibility_checks as admissibility_checks
from ._admissible import count_equilibria as count_equilibria
from ._admissible import drop_posterior_intervals as drop_posterior_intervals
from ._admissible import fit_static_admissible as fit_static_admissible
from ._admissible import potential_model as potential_model
from ._admissible import sample_posterior as sample_posterior
from ._augmented import AugmentedResponse as AugmentedResponse
from ._augmented import simulate_augmented as simulate_augmented
from ._calibration import CalibrationResult as CalibrationResult
from ._calibration import calibrate_article as calibrate_article
from ._diagnosis import Diagnosis as Diagnosis
from ._diagnosis import Thresholds as Thresholds
from ._diagnosis import check_recordings as check_recordings
from ._diagnosis import diagnose as diagnose
from ._diagnosis import identify_baseline as identify_baseline
from ._diagnosis_candidates import FITTED_LAWS as FITTED_LAWS
from ._diagnosis_candidates import CandidateFit as CandidateFit
from ._diagnosis_synthetic import (
    concealed_case as concealed_case,
)
from ._diagnosis_views import nrmse as nrmse
from ._diagnosis_views import restoring_force as restoring_force
from ._frf_estimation import FRFEstimate as FRFEstimate
from ._frf_estimation import estimate_frf as estimate_frf
from ._frf_estimation import merge_frf as merge_frf
from ._gear_studies import TABLE2_READINGS as TABLE2_READINGS
from ._gear_studies import gear_recovery_check as gear_recovery_check
from ._gear_studies import identify_gear_table2 as identify_gear_table2
from ._gear_studies import landing_gear_table_test as landing_gear_table_test
from ._held_out import held_out_check as held_out_check
from ._held_out import held_out_drop_check as held_out_drop_check
from ._lsfd import LSFDResult as LSFDResult
from ._lsfd import lsfd as lsfd
from ._modal_identification import ModalResult as ModalResult
from ._modal_identification import identify_modal as identify_modal
from ._modal_plots import plot_frf_fit as plot_frf_fit
from ._modal_plots import plot_mac as plot_mac
from ._modal_plots import plot_stabilisation as plot_stabilisation
from ._modal_tools import frf_correlation as frf_correlation
from ._modal_tools import frf_error as frf_error
from ._modal_tools import mac as mac
from ._modal_tools import modal_phase_collinearity as modal_phase_collinearity
from ._modal_tools import real_modes as real_modes
from ._modal_tools import synthesize_frf as synthesize_frf
from ._plscf import NoStablePoleError as NoStablePoleError
from ._plscf import StabilisationDiagram as StabilisationDiagram
from ._plscf import select_poles as select_poles
from ._plscf import select_poles_near as select_poles_near
from ._plscf import stabilisation_diagram as stabilisation_diagram
from ._static_fit import StaticFit as StaticFit
from ._static_fit import fit_static as fit_static
from ._static_fit import fit_static_direct as fit_static_direct
from ._static_fit import fit_static_output_error as fit_static_output_error
from ._static_fit import solve_static as solve_static
from ._static_fit import static_misfit as static_misfit
from ._static_plots import (
    plot_static_fit as plot_static_fit,
)
from ._static_structure import DominantModeStructure as DominantModeStructure
from ._static_structure import StructuredFit as StructuredFit
from ._static_structure import dominant_mode_structure as dominant_mode_structure
from ._static_structure import fit_static_dominant_mode as fit_static_dominant_mode
from ._static_structure import fit_static_monotone_cascade as fit_static_monotone_cascade
from ._static_test import StaticTest as StaticTest
from ._static_test import read_static_test as read_static_test
from ._static_test import write_static_test as write_static_test
from ._studies import article_static_test as article_static_test
from ._studies import best_linear_rms as best_linear_rms
from ._studies import fit_published as fit_published
from ._studies import recovery_fit as recovery_fit
from ._studies import unique_equilibrium_check as unique_equilibrium_check
from ._uff import read_recording_any as read_recording_any
from ._uff import read_uff_frf as read_uff_frf
from ._uff import read_uff_recording as read_uff_recording
from ._uff import write_uff_frf as write_uff_frf
from ._uff import write_uff_modes as write_uff_modes
from ._uff import write_uff_recording as write_uff_recording
from ._wing_studies import identify_wing as identify_wing
from ._wing_studies import identify_wing_admissible as identify_wing_admissible
from ._wing_studies import wing_flight_linear as wing_flight_linear
from ._wing_studies import wing_monotone_check as wing_monotone_check
from ._wing_studies import wing_recovery_check as wing_recovery_check
from ._wing_studies import wing_recovery_patterns as wing_recovery_patterns
from ._wing_studies import wing_table_test as wing_table_test
from ._wing_studies import wing_torque_distribution as wing_torque_distribution
from ._wing_studies import wing_torsion_check as wing_torsion_check

# The public names (what the API reference documents).
__all__ = [
    "admissibility_checks",
    "AdmissibleFit",
    "article_static_test",
    "AugmentedResponse",
    "best_linear_rms",
    "calibrate_article",
    "CalibrationResult",
    "CandidateFit",
    "check_recordings",
    "concealed_case",
    "count_equilibria",
    "diagnose",
    "Diagnosis",
    "dominant_mode_structure",
    "DominantModeStructure",
    "drop_posterior_intervals",
    "estimate_frf",
    "fit_published",
    "fit_static",
    "fit_static_admissible",
    "fit_static_direct",
    "fit_static_dominant_mode",
    "fit_static_monotone_cascade",
    "fit_static_output_error",
    "FITTED_LAWS",
    "frf_correlation",
    "frf_error",
    "FRFEstimate",
    "GaussianPrior",
    "gear_recovery_check",
    "held_out_check",
    "held_out_drop_check",
    "identify_baseline",
    "identify_gear_table2",
    "identify_modal",
    "identify_wing",
    "identify_wing_admissible",
    "landing_gear_table_test",
    "lsfd",
    "LSFDResult",
    "mac",
    "merge_frf",
    "modal_phase_collinearity",
    "ModalResult",
    "NoStablePoleError",
    "nrmse",
    "plot_frf_fit",
    "plot_mac",
    "plot_stabilisation",
    "plot_static_fit",
    "potential_model",
    "read_recording_any",
    "read_static_test",
    "read_uff_frf",
    "read_uff_recording",
    "real_modes",
    "recovery_fit",
    "restoring_force",
    "sample_posterior",
    "select_poles",
    "select_poles_near",
    "simulate_augmented",
    "solve_static",
    "stabilisation_diagram",
    "StabilisationDiagram",
    "static_misfit",
    "StaticFit",
    "StaticTest",
    "StructuredFit",
    "synthesize_frf",
    "TABLE2_READINGS",
    "Thresholds",
    "unique_equilibrium_check",
    "wing_flight_linear",
    "wing_monotone_check",
    "wing_recovery_check",
    "wing_recovery_patterns",
    "wing_table_test",
    "wing_torque_distribution",
    "wing_torsion_check",
    "write_static_test",
    "write_uff_frf",
    "write_uff_modes",
    "write_uff_recording",
]
