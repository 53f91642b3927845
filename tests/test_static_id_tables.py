"""The published static tables (seed 000 Table 2, seed 001 Table 3) with the documented stand-in linear ROMs."""

import warnings

import numpy as np
import pytest

import identification
import rom


def test_gear_single_mode_cubic_matches_the_issue_figure():
    # one mode carrying the table's small-load compliance: the issue quotes ~0.33 mm (linear line 0.43 mm)
    model = rom.landing_gear_stand_in(1).linear()
    test = identification.landing_gear_table_test()
    fit = identification.fit_static_output_error(model, test)
    assert fit.solver["result"] == "successful"
    assert fit.identifiability["rank"] == fit.identifiability["n_params"] == 2
    assert fit.rms <= 0.335e-3
    np.testing.assert_allclose(identification.best_linear_rms(test), 0.43e-3, rtol=0.01)
    # output error is never worse than the papers' direct form on the displacement misfit
    assert fit.rms <= identification.fit_static_direct(model, test).rms + 1e-9
    # the table's range is recorded: downward load and deflection
    v = fit.model.meta["validity"]
    assert v["load_min"]["wheel:z"] == -1000.0 and v["y_min"]["wheel:z"] == pytest.approx(-28.6e-3, rel=0.05)


@pytest.mark.slow
@pytest.mark.parametrize("name, target", [("landing_gear", 0.33e-3), ("composite_wing", 0.26e-3)])
def test_published_tables_four_modes(name, target):
    model = rom.landing_gear_stand_in(4) if name == "landing_gear" else rom.wing_stand_in(4)
    test = identification.landing_gear_table_test() if name == "landing_gear" else identification.wing_table_test()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = identification.fit_static_output_error(model, test, regularisation=1e-6)  # papers' general form
    assert fit.rms <= target
    # one measured point, one load direction: the report must say the 4-mode terms are not all determined
    assert fit.identifiability["rank"] < fit.identifiability["n_params"]
    assert any("determines only" in str(w.message) for w in caught)
