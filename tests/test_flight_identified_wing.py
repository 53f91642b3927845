"""The wing ROM identified from the virtual modal test + seed 001 Table 3 flies (static stage -> flight/gust stages)."""

import warnings
from pathlib import Path

import numpy as np
import pytest

import identification
import rom
from identification._wing_studies import MONOTONE_FACTOR
from rom.cli.reproduce import Context
from rom.cli.stages import _wing


@pytest.fixture(scope="module")
def identified():
    """Modes 1-4 of the virtual wing article at tip:z + the six areas, Table 3 fitted with the structural prior
    and the tip deflection kept monotone (what the static-identification stage delivers)."""
    lin, note = identification.wing_flight_linear()
    assert "article" in note and lin.dofs == rom.FLIGHT_DOFS and lin.n_modes == 4
    test = identification.wing_table_test()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = identification.fit_static_monotone_cascade(lin, test, monotone_factor=MONOTONE_FACTOR)
    return lin, test, fit


def test_structured_fit_meets_table_3_and_is_stable(identified):
    lin, test, fit = identified
    assert fit.rms <= 0.26e-3  # issue 5 target for Table 3 (linear ROM ~9 mm)
    assert fit.fit.rms_linear > 5e-3
    s = fit.structure
    assert s.dominant == 0 and s.driven == (0, 3)  # first bending carries the tip, mode 4 the shape change
    # the article is calibrated with Table 3's small-load slope (0.08335 mm/N): modes 1-4 within 0.6 %
    f = test.force_matrix(lin.dofs)
    phi, w2 = np.asarray(lin.phi), np.asarray(lin.omega) ** 2
    compliance = (f[0] @ phi / w2) @ phi[0] / test.total_load[0]
    assert compliance == pytest.approx(0.08335e-3, rel=6e-3)
    # without the monotone penalty the same coefficients fit closer but the tip turns over (~1.35x)
    assert fit.unconstrained is not None and fit.unconstrained["rms_mm"] < 1e3 * fit.rms
    assert fit.monotone and set(fit.coefficients) == {"a[1](q1*q1)", "b[1](q1*q1*q1)", "a[4](q1*q1)",
                                                      "b[4](q1*q1*q1)"}
    d = fit.coefficients
    assert d["b[1](q1*q1*q1)"] > 0 and d["a[1](q1*q1)"] ** 2 < 3 * w2[0] * d["b[1](q1*q1*q1)"]
    # a one-way cascade q1 -> q4, the other modes linear
    a, b = np.asarray(fit.model.quadratic), np.asarray(fit.model.cubic)
    assert np.count_nonzero(a) == 2 and np.count_nonzero(b) == 2
    assert np.count_nonzero(a[1:3]) == 0 and np.count_nonzero(b[1:3]) == 0
    # one converged equilibrium branch from zero to 3x the largest test load, the tip rising all the way
    ok, grows_to, _ = identification.unique_equilibrium_check(fit.model, test, factor=3.0, n=121)
    assert ok and grows_to == 3.0
    # beyond the test the tip lies between the linear ROM's and the test-range hardening's: at the
    # mission's peak lift (~1.48x the largest test load) and at 3x
    k = int(np.argmax(test.total_load))
    for mult in (1.48, 3.0):
        q = np.asarray(identification.solve_static(fit.model, mult * f[k][None, :]))[0]
        tip, lin_tip = q @ phi[0], mult * (f[k] @ phi / w2) @ phi[0]
        assert test.displacement_matrix()[k, 0] < tip < lin_tip
    # the delivered ROM re-solved on the table gives the reported RMS
    q = identification.solve_static(fit.model, test.force_matrix(fit.model.dofs))
    tip = np.asarray(q) @ np.asarray(fit.model.phi)[fit.model.dof_index("tip:z")]
    np.testing.assert_allclose(np.sqrt(np.mean((tip - test.displacement_matrix()[:, 0]) ** 2)), fit.rms, rtol=1e-6)


def test_trim_of_the_identified_wing_is_the_static_solution(identified):
    _, test, fit = identified
    fs = rom.flight_system(fit.model)
    tr = rom.trim(fs, 100.0, 1000.0)
    assert bool(tr.converged) and float(tr.residual_accel_g) < 1e-6
    tip = float(fs.tip_deflection(tr.qw))
    # the aeroelastic trim deflection is the static ROM solution under the same strip loads
    q_static, res = rom.static_deflection(fit.model, tr.loads.dof_force)
    np.testing.assert_allclose(np.asarray(tr.qw), np.asarray(q_static), rtol=1e-6, atol=1e-12)
    # on the tested branch: near the table's deflection at the half-wing lift (within 25 %: the flight's
    # Schrenk loading sits further outboard than the test's area shares), not the unstructured fit's
    # spurious ~0.3 m equilibrium
    lift = float(tr.loads.wing_lift)
    table = np.interp(lift, test.load_axis(), test.displacement_matrix()[:, 0])
    assert 700.0 < lift < 1080.0 and abs(tip - table) < 0.25 * table


def _ctx_with(wing):
    logs = []
    ctx = Context(out=Path("."), quick=True)
    ctx.log = logs.append
    if wing is not None:
        ctx.artifacts["wing_rom"] = wing
    return ctx, logs


def test_wing_fallback_is_guarded_and_reported(identified):
    wing = identified[2].model
    calls = []

    def study(w):
        calls.append(w)
        return "ok" if w is not None else "stand-in result"

    ctx, _ = _ctx_with(wing)
    r = _wing.run_with_wing(ctx, "mission", study, ok=lambda res: res == "ok", why=lambda res: "x")
    assert (r.source, r.fell_back, r.note, calls) == ("identified", False, "", [wing])
    calls.clear()
    r = _wing.run_with_wing(ctx, "mission", study, ok=lambda res: False, why=lambda res: "diverged")
    assert r.source == "stand-in" and r.fell_back and r.failed == "ok" and r.result == "stand-in result"
    assert "diverged" in r.note and calls == [wing, None]
    # no artefact, or one without the load DOFs: the stand-in, said so
    for art in (None, rom.ModalROM([10.0], [0.02], [[1.0]], ("tip:z",))):
        ctx, _ = _ctx_with(art)
        r = _wing.run_with_wing(ctx, "mission", study, ok=lambda res: True, why=lambda res: "")
        assert r.source == "stand-in" and not r.fell_back and "stand-in" in r.wing


@pytest.mark.slow
def test_identified_wing_flies_the_quick_mission_and_gusts(identified, tmp_path):
    from rom.cli.stages import flight, gust

    wing = identified[2].model.with_meta(label="test wing")
    ctx, _ = _ctx_with(wing)
    ctx.out = tmp_path
    m = flight.run(ctx)["composite_wing"]["mission"]
    assert m["source"] == "identified" and not m["fallback"]
    assert m["landed"] and m["coupling_converged_every_step"]
    assert m["altitude_hold_error_m"] <= 20.0 and m["speed_hold_error_m_s"] <= 3.0
    assert 1000.0 < m["max_lift_n"] < 2000.0
    # the stiffening wing deflects less than its linear part (quick mission: ~100 vs ~155 mm)
    li = ctx.artifacts["flight_summary"]["variants"]["linear wing ROM"]
    assert 40.0 < m["max_tip_deflection_mm"] < li["max_tip_deflection_mm"]
    g = gust.run(ctx)["composite_wing"]["gust"]
    assert g["source"] == "identified" and g["failed_cases"] == 0 and g["cases"] == 16
    assert g["max_root_moment_nm"] > 0 and g["max_tip_deflection_mm"] > 0


@pytest.mark.slow
def test_unstructured_fit_of_table_3_fails_beyond_the_test(identified):
    # why the structural prior: all 120 general-form coefficients with a weak prior fit Table 3 more
    # closely but lose the equilibrium branch / turn the tip over well before 3x the test load.  (With
    # the article's earlier too-soft linear part it also trimmed on a spurious far equilibrium; since
    # the article starts at Table 3's slope its trim is the normal one.)
    lin, test, fit = identified
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loose = identification.fit_static_output_error(lin, test, regularisation=1e-6, max_steps=60)
    assert loose.rms < fit.rms
    ok, grows_to, _ = identification.unique_equilibrium_check(loose.model, test, factor=3.0, n=121)
    assert not ok or grows_to < 2.0
