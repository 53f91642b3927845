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
    """Modes 1-4 of the virtual wing article at tip:z + the six areas, with the twist rows measured from its
    leading/trailing-edge sensor pairs (issue 21 point 1), Table 3 fitted with the structural prior and the tip
    deflection kept monotone (what the static-identification stage delivered before the admissible fit)."""
    lin, note = identification.wing_flight_linear()
    assert "article" in note and lin.dofs == rom.FLIGHT_DOFS + ("tip:ry",) + rom.aero.TWIST_DOFS
    assert lin.n_modes == 4
    test = identification.wing_table_test()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = identification.fit_static_monotone_cascade(lin, test, monotone_factor=MONOTONE_FACTOR)
    return lin, test, fit


@pytest.fixture(scope="module")
def admissible(identified):
    """The delivered wing ROM (issue 21 point 2): Table 3 by identification.fit_static_admissible, tangent positive
    definite within +-4 g; the order is the one the full AICc selection picks (mode 1, cubic + quartic potential),
    fixed here to keep the default suite fast (the stage runs the selection)."""
    lin, test, _ = identified
    return identification.identify_wing_admissible(lin, test, order=(1, ("quadratic", "cubic")))


def test_admissible_wing_rom_is_monotone_to_4g_and_the_cascade_is_not(identified, admissible):
    """Static equilibria at 81 load factors 0-4 g (x half the 160 kg weight) along the Table 3 and the flight (strip
    lift) distributions: every DOF of the admissible ROM rises all the way; the monotone cascade (constrained only
    along Table 3's tip up to 3.3x) turns over -- the tangent constraint over the stated range is what makes the
    difference.  Compared with the linear ROM (an independent closed form) and Table 3 (what it was fitted to)."""
    lin, test, cascade = identified
    fit, check = admissible
    assert check["monotone"] and set(check["paths"]) == {"table3", "flight"}
    assert check["max_load_factor"] == 4.0 and check["half_weight_n"] == pytest.approx(160 * 9.80665 / 2)
    for p in check["paths"].values():
        assert p["converged"] and p["first_decrease"] is None
        assert np.all(np.diff(p["tip_mm"]) > 0)
    assert fit.admissible["admissible"] and fit.admissible["load_range_n"][1] == pytest.approx(4 * 160 * 9.80665 / 2)
    assert fit.model.meta["monotone_check"]["monotone"] and fit.model.meta["validity"]["y_max"]["tip:z"] > 0.07
    old = identification.wing_monotone_check(cascade.model)
    assert not old["monotone"]
    falls = old["paths"]["flight"]["first_decrease"]
    assert falls is not None and falls["dof"] == "tip:z" and 3.0 < falls["load_factor"] <= 4.0
    # the cascade plateaus: its tip gains < 5 mm from 3 g to 4 g along Table 3, the admissible ROM keeps hardening
    # smoothly (10-20 mm per g) and stays below the linear ROM
    t_old, t_new = old["paths"]["table3"]["tip_mm"], check["paths"]["table3"]["tip_mm"]
    assert t_old[4] - t_old[3] < 5.0 and 10.0 < t_new[4] - t_new[3] < 20.0
    f = test.force_matrix(lin.dofs)
    k = int(np.argmax(test.total_load))
    phi, w2 = np.asarray(lin.phi), np.asarray(lin.omega) ** 2
    lin_tip_4g = 1e3 * (4 * check["half_weight_n"] / test.total_load[k]) * (f[k] @ phi / w2) @ phi[0]
    assert t_new[4] < lin_tip_4g
    # Table 3 (fitted): within 0.4 mm RMS (the linear ROM: ~7 mm)
    assert fit.rms < 0.4e-3 and fit.rms_linear > 5e-3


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
    # spurious ~0.3 m equilibrium.  With the twist rows (issue 21 point 1) the camber moment twists the tip
    # nose-down at 100 m/s (wash-out), moving the lift inboard, so this comparison is made on the same ROM with its
    # twist rows zeroed (the bending-only branch); the twisting wing bends less than it, still upward
    lift = float(tr.loads.wing_lift)
    twist_rows = [fit.model.dof_index(d) for d in ("tip:ry",) + rom.aero.TWIST_DOFS]
    phi_flat = np.asarray(fit.model.phi).copy()
    phi_flat[twist_rows] = 0.0
    flat = rom.ModalROM(fit.model.omega, fit.model.zeta, phi_flat, fit.model.dofs, fit.model.quadratic,
                        fit.model.cubic, meta=fit.model.meta)
    fs_flat = rom.flight_system(flat)
    tr_flat = rom.trim(fs_flat, 100.0, 1000.0)
    tip_flat, lift_flat = float(fs_flat.tip_deflection(tr_flat.qw)), float(tr_flat.loads.wing_lift)
    table = np.interp(lift_flat, test.load_axis(), test.displacement_matrix()[:, 0])
    assert bool(tr_flat.converged) and 700.0 < lift_flat < 1080.0 and abs(tip_flat - table) < 0.25 * table
    assert 700.0 < lift < 1080.0 and 0.0 < tip < tip_flat and float(fs.tip_twist(tr.qw)) < 0.0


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
def test_identified_wing_flies_the_quick_mission_and_gusts(admissible, tmp_path):
    from rom.cli.stages import flight, gust

    wing = admissible[0].model.with_meta(label="test wing")
    ctx, _ = _ctx_with(wing)
    ctx.out = tmp_path
    cw = flight.run(ctx)["composite_wing"]
    m = cw["mission"]
    assert m["source"] == "identified" and not m["fallback"]
    assert m["landed"] and m["coupling_converged_every_step"]
    assert m["altitude_hold_error_m"] <= 20.0 and m["speed_hold_error_m_s"] <= 3.0
    assert 1000.0 < m["max_lift_n"] < 2000.0
    # the stiffening wing deflects less than its linear part (quick mission: ~100 vs ~155 mm)
    li = ctx.artifacts["flight_summary"]["variants"]["linear wing ROM"]
    assert 40.0 < m["max_tip_deflection_mm"] < li["max_tip_deflection_mm"]
    # issue 21 points 1, 6: the mission flies the twist rows; at speed the camber moment twists the tip nose-down
    tor = cw["torsion"]
    assert tor["flown_rom_carries_twist"] and tor["mission_tip_twist_range_deg"][0] < -1.0
    assert tor["mission_max_hold_q_over_strip_divergence_q"] < 1.0
    gw = gust.run(ctx)["composite_wing"]
    g = gw["gust"]
    # with torsion the sharpest full-amplitude gust at 130 m/s (beyond the published 102.8 m/s) takes the tip strips
    # past the tables' -12 deg edge and may fail to converge: flagged, and only failures within the envelope count
    assert g["source"] == "identified" and g["cases"] == 16
    assert g["failed_cases"] == g["failed_cases_beyond_published_max_speed"] <= 2
    assert gw["torsion"]["gust_tip_twist_range_deg"][0] < -5.0
    assert g["max_root_moment_nm"] > 0 and g["max_tip_deflection_mm"] > 0
    # issue 21 point 2: both carry a verdict against the identified range; 1 g already reaches Table 3's tip
    for v in (m["validity"], g["validity"]):
        assert v["verdict"] in ("extrapolated", "invalid") and v["tip_deflection_ratio"] > 1.0
        assert v["equilibrium"]["exists"]
    # issue 21 point 4: the papers' comparison, and its figure
    c = cw["rigid_vs_flexible"]
    assert c["all_converged"] and c["trim"]["rigid"]["tip_deflection_mm"] == [0.0] * len(c["speeds_m_s"])
    assert set(c["mission"]) == {"rigid", "linear", "nonlinear"}
    assert (tmp_path / "flight" / "rigid_vs_flexible.png").exists()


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
