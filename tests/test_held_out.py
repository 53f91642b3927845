"""The out-of-sample check (issue 19): a ROM identified on some load paths of the virtual gear article's static
test (synthetic full-order stand-in) predicts a held-out load path; is the article inside the ROM's own band?"""

from typing import Any

import numpy as np
import pytest

import identification
import rom


@pytest.fixture(scope="module")
def article():
    from rom.articles import landing_gear_article

    return landing_gear_article()


def _check_physics(r):
    assert r["map_converged"] and r["n_samples"] >= 3
    # the held-out path was not fitted: its error is a prediction error, and the nonlinear ROM predicts it
    # better than the linear ROM does (the article is nonlinear at these loads)
    assert r["rms_held_out_mm"] < r["rms_held_out_mm_linear_rom"]
    assert r["within_interval"] == (r["fraction_inside_predictive"] == 1.0)
    assert 0.0 <= r["fraction_inside_credible"] <= r["fraction_inside_predictive"] <= 1.0
    assert "out-of-sample" in r["what"] and "synthetic" in r["what"]


@pytest.mark.slow  # measured 840 s on the shared 2-core machine (load ~14; mostly compilation)
def test_held_out_load_path_small(article):
    """Training: vertical +-1 kN and lateral +-300 N ramps (3 steps each way); held out: both together."""
    r = identification.held_out_check(article, n_steps=3, n_samples=24, max_modes=1)
    _check_physics(r)
    assert r["train_paths"] == identification._held_out.GEAR_TRAIN_PATHS
    with pytest.raises(ValueError, match="held_out_path"):
        identification.held_out_check(article, train_paths={"v": {"wheel:z": 1000.0}},
                                      held_out_path={"wheel:z": 1000.0})


@pytest.mark.slow
def test_held_out_load_path_full(article):
    """The main job's full-run size: 5 steps per ramp, 48 posterior draws, one mode (with up to two modes by
    AICc no posterior draw solved the held-out path: measured 2026-12-17, reported as a RuntimeError)."""
    r = identification.held_out_check(article, n_steps=5, n_samples=48, max_modes=1)
    _check_physics(r)
    assert np.isfinite(r["max_abs_error_mm"])


def test_held_out_drop_check_rejects_bad_input(article):
    """Fast: the argument checks run before any static test or fit."""
    with pytest.raises(ValueError, match="held_out_path"):
        identification.held_out_drop_check(article, train_paths={"v": {"wheel:z": 5000.0}},
                                           held_out_path={"wheel:z": 5000.0})
    with pytest.raises(ValueError, match="n_samples"):
        identification.held_out_drop_check(article, n_samples=3)
    with pytest.raises(ValueError, match="level"):
        identification.held_out_drop_check(article, level=1.5)
    with pytest.raises(ValueError, match="discrepancy"):
        identification.held_out_drop_check(article, discrepancy="held_out_residual")


def test_interval_coverage_flags_a_perturbed_reference():
    """Negative control of the coverage verdict: draws N(100, 2^2); the reference inside is covered, the same
    reference moved past the interval's end (the 'article' perturbed by 3 half-widths) is flagged outside."""
    from identification._held_out import interval_coverage

    y = np.random.default_rng(0).normal(100.0, 2.0, 4000)
    inside = interval_coverage(y, 100.5)
    assert inside["covered"] and inside["ci"][0] < 100.5 < inside["ci"][1]
    assert inside["half_width_rel_pct"] == pytest.approx(100 * 1.96 * 2.0 / 100.5, rel=0.05)  # normal quantile
    lo, hi = inside["ci"]
    assert inside["margin_rel_pct"] == pytest.approx(100 * min(100.5 - lo, hi - 100.5) / 100.5)
    moved = interval_coverage(y, 100.0 * (1 + 3 * inside["half_width_rel_pct"] / 100))
    assert not moved["covered"] and moved["margin_rel_pct"] < 0
    assert interval_coverage(y[:2], 100.0)["ci"] is None  # too few successful draws: no interval, not covered


def test_load_direction_bracket_closed_forms():
    """Fast: the angles from the held-out drop line F_y = -0.8 F_z to the nearest training lines, against closed
    forms.  R4's inward-scrub lines (-0.5, -1.1) bracket it tightly; R3's vertical and lateral lines bracket it
    only as a 90 degree wedge; the first design (vertical, outward scrub) leaves one side open (extrapolation)."""
    from identification import _held_out as h

    deg = lambda r: np.degrees(np.arctan(r))  # noqa: E731 - angle of F_y = -r F_z from the vertical
    r4 = h.load_direction_bracket(h.GEAR_DROP_TRAIN_PATHS_BRACKETING, h.GEAR_DROP_HELD_OUT_PATH)
    assert r4["bracketed"] and r4["plane"] == ("wheel:y", "wheel:z")
    assert r4["below_deg"] == pytest.approx(deg(0.5) - deg(0.8)) and r4["above_deg"] == pytest.approx(deg(1.1) - deg(0.8))
    r3 = h.load_direction_bracket(h.GEAR_DROP_TRAIN_PATHS_R3, h.GEAR_DROP_HELD_OUT_PATH)
    assert r3["below_deg"] == pytest.approx(-deg(0.8)) and r3["above_deg"] == pytest.approx(90 - deg(0.8))
    first = h.load_direction_bracket(h.GEAR_DROP_TRAIN_PATHS_2026_12_17, h.GEAR_DROP_HELD_OUT_PATH)
    assert not first["bracketed"] and first["above_deg"] is None
    # the sign of a path does not matter (each is ramped both ways)
    flipped = {k: {d: -v for d, v in p.items()} for k, p in h.GEAR_DROP_TRAIN_PATHS_BRACKETING.items()}
    again = h.load_direction_bracket(flipped, h.GEAR_DROP_HELD_OUT_PATH)
    assert again["bracketed"] and [again["below_deg"], again["above_deg"]] == pytest.approx([r4["below_deg"],
                                                                                          r4["above_deg"]])
    assert h.GEAR_DROP_TRAIN_PATHS is h.GEAR_DROP_TRAIN_PATHS_BRACKETING  # R4 is the default design
    with pytest.raises(ValueError, match="two DOFs"):
        h.load_direction_bracket({"v": {"wheel:z": 1.0}}, {"wheel:z": 1.0, "wheel:y": 1.0, "wheel:x": 1.0})


def _two_path_test(truth, stiffer_lateral=1.0, n_steps=3, load=3000.0):
    """SYNTHETIC static test of ``truth``: vertical then lateral ramps (``n_steps`` each, both ways, to ``load`` N),
    ordered as article_static_test orders patterns; ``stiffer_lateral`` divides the lateral path's displacements
    (a direction-dependent stiffness the one-mode potential cannot follow); 0.01 mm gauge noise."""
    from identification._studies import static_response

    frac = np.arange(1, n_steps + 1) / n_steps
    ramp = np.concatenate([frac, -frac]) * load
    zero = np.zeros_like(ramp)
    fy, fz = np.concatenate([zero, ramp]), np.concatenate([ramp, zero])
    forces = np.stack([fy, fz], 1)  # the model's dof order (wheel:y, wheel:z)
    y, ok = static_response(truth, forces)
    assert ok.all()
    y[2 * n_steps:] /= stiffer_lateral
    y += np.random.default_rng(5).normal(0.0, 1e-5, y.shape)  # 0.01 mm gauge noise
    return identification.StaticTest({"wheel:y": fy, "wheel:z": fz}, {"wheel:y": y[:, 0], "wheel:z": y[:, 1]},
                                     label="synthetic two-path test")


def test_leave_one_path_out_is_zero_for_an_exact_form_and_sees_a_direction_dependent_stiffness():
    """Fast: leave-one-path-out on SYNTHETIC data of a known one-mode hardening potential (quartic, +20 % tangent
    stiffness at 3 kN).  The model form is exact, so each fold (fitted on the other path) predicts the left-out
    path: s ~ 0.  Negative control: the lateral path made 25 % stiffer (direction dependence the form cannot
    follow): the fold fitted on it predicts the vertical path too stiff, so the article is more compliant than
    the ROM (mean log ratio > 0) and s is of the order log 1.25."""
    from identification._held_out import leave_one_path_out

    w = 2 * np.pi * 34.0
    lin = rom.ModalROM([w], [0.02], [[0.8], [1.164]], ("wheel:y", "wheel:z"))
    q3 = 1.164 * 3000.0 / w**2  # linear modal amplitude at 3 kN vertical
    truth = identification.potential_model(lin, [(0, 0, 0, 0)], [0.2 * w**2 / (4 * q3**2)])
    kw: dict[str, Any] = dict(admissible_load=3000.0, cross_validate=False)
    exact = leave_one_path_out(lin, _two_path_test(truth), ["vertical", "lateral"], 3, (1, ("cubic",)), **kw)
    assert exact["n_errors"] == 4  # the vertical path's |F_z| >= 1.5 kN steps; the lateral path has F_z = 0
    assert exact["relative_std"] < 1e-3, exact
    assert [f["left_out"] for f in exact["folds"]] == ["vertical", "lateral"]
    assert all(f["rms_left_out_mm"] < 0.05 for f in exact["folds"])
    off = leave_one_path_out(lin, _two_path_test(truth, 1.25), ["vertical", "lateral"], 3, (1, ("cubic",)), **kw)
    assert off["mean_log_ratio"] > 0.05 and 0.05 < off["relative_std"] < 2 * np.log(1.25), off
    with pytest.raises(ValueError, match="load steps"):
        leave_one_path_out(lin, _two_path_test(truth), ["vertical", "lateral", "third"], 3, (1, ("cubic",)), **kw)


@pytest.mark.slow  # measured 494 s on the shared 2-core machine (load ~7; 3 LOO folds, 3 intervals, 32 draws)
def test_held_out_drop_check(article):
    """Issue 19's held-out DROP check, design R4 (the default; synthetic stand-in article, its full-order drop
    the reference): training lines vertical and inward scrub F_y = -0.5 / -1.1 F_z BRACKET the held-out drop
    line F_y = -0.8 F_z.  Measured 2026-12-18 (identification.held_out_drop_check's History): it HOLDS, 6 of 6,
    narrowly (B's and C's peak force lie 0.05 % / 0.04 % inside the lower end; with draw seed 1 they fall
    outside, 4 of 6, with seed 2 inside: the coverage is marginal).  The main job's size (32 draws, seed 0),
    so these are the documented numbers.  Pinned: the order and fit, the out-of-path errors from the
    training lines only (the fold extrapolating to -1.1 sees the article softer), the MAP errors against the
    article, the negative control (posterior alone misses everything), the coverage, and that B's and C's MAP
    drops leave the certified modal box.  If the coverage verdict flips, re-measure and update the History."""
    from identification import _held_out as h

    r = identification.held_out_drop_check(article, n_steps=4, n_samples=32)
    assert "synthetic" in r["what"] and r["reference"].startswith("full-order")
    assert r["train_paths"] == h.GEAR_DROP_TRAIN_PATHS_BRACKETING and r["held_out_path"] == h.GEAR_DROP_HELD_OUT_PATH
    assert r["held_out_path"] not in r["train_paths"].values() and r["held_out_bracket"]["bracketed"]
    assert r["held_out_static_converged"] and r["modes"] == [1] and r["terms"] == ["quadratic", "cubic"]
    chosen = [o for o in r["order_selection"] if o["chosen"]]
    assert len(chosen) == 1 and all(o["aicc"] > chosen[0]["aicc"] for o in r["order_selection"] if not o["chosen"])
    # the nonlinear ROM fits and predicts the static paths better than the linear one (16.2 mm)
    linear = [o for o in r["order_selection"] if not o["terms"]][0]
    assert r["rms_train_mm"] == pytest.approx(10.56, abs=0.05) and linear["rms_mm"] > 1.5 * r["rms_train_mm"]
    assert r["rms_held_out_static_mm"] == pytest.approx(11.81, abs=0.05)
    d = r["discrepancy"]
    assert r["discrepancy_method"] == d["method"] == "leave_one_path_out"
    assert [f["left_out"] for f in d["folds"]] == list(r["train_paths"])
    assert d["n_errors"] == 18 and [f["drop_range_steps"] for f in d["folds"]] == [6, 6, 6]
    assert all(f["converged_left_out"] == f["n_left_out"] for f in d["folds"])
    steepest = d["folds"][2]["log_secant_compliance_ratio"]  # -1.1 left out: fitted on the stiffer lines
    assert min(steepest[:3]) > 0.2 and max(steepest[3:]) < 0  # article softer in compression, stiffer in extension
    assert d["relative_std"] == pytest.approx(0.2437, abs=0.002) and d["training_residual_relative_std"] == (
        pytest.approx(0.1621, abs=0.002))
    covered = []
    for name, c in r["cases"].items():
        assert c["full_order_succeeded"] and c["map_succeeded"] and c["n_failed"] == 0
        for key in ("peak_tire_force_n", "max_deflection_mm", "peak_acceleration_g"):
            q = c[key]
            lo, hi = q["ci"]
            assert q["covered"] == (lo <= q["article_full_order"] <= hi)
            assert q["half_width_rel_pct"] > 5 * q["half_width_rel_pct_posterior_only"]
            # the larger s (leave one path out) gives the wider interval (same draws, same xi)
            assert q["half_width_rel_pct"] > q["half_width_rel_pct_training_residual"]
            assert sum(q[f"share_{s}"] for s in ("test_scatter", "prior", "discrepancy")) == pytest.approx(1.0)
            assert q["share_discrepancy"] > 0.9
        f = c["peak_tire_force_n"]
        assert not f["covered_posterior_only"]  # negative control: posterior without model-form error misses
        assert f["rom_map"] > f["article_full_order"]  # the ROM is stiffer than the article on the drop line
        covered += [f["covered"], c["max_deflection_mm"]["covered"]]
    errors = [[r["cases"][c][k]["rel_error_map_pct"] for c in "ABC"] for k in ("peak_tire_force_n", "max_deflection_mm")]
    assert errors == [pytest.approx([5.8, 12.4, 11.8], abs=0.1), pytest.approx([-8.6, -14.2, -14.6], abs=0.1)]
    # validity of the MAP drops: A inside the certified range, B and C leave the modal box where the tangent was
    # proven positive definite (the box is set along the -1.1 step, which mode 1 barely feels)
    assert r["cases"]["A"]["validity"]["usable"]
    for name in "BC":
        v = r["cases"][name]["validity"]
        assert v["verdict"] == "invalid" and "tangent stiffness was shown positive definite" in v["messages"][0]
    assert r["n_covered"] == {"leave_one_path_out": 6, "posterior_only": 0, "training_residual": 4}
    assert r["n_checked"] == 6 and r["within_interval"] == all(covered)
    # measured: holds, on a knife edge (the two smallest margins are B's and C's peak force, < 0.1 %)
    assert r["within_interval"]
    m = r["closest_margin"]
    assert m["quantity"] == "peak_tire_force_n" and m["case"] == "C" and 0 < m["margin_rel_pct"] < 0.1
