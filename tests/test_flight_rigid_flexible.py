"""Rigid vs linear-flexible vs nonlinear-flexible wing (issue 21 point 4) and the flight/gust validity verdicts
(point 2)."""

from types import SimpleNamespace

import numpy as np
import pytest

import rom
from rom._validity import validity_range


@pytest.fixture(scope="module")
def comparison():
    return rom.rigid_vs_flexible(speeds=(60.0, 100.0), altitude_m=1000.0)


def test_rigid_wing_has_no_elastic_deflection_and_flexible_trims_are_the_static_rom_solutions(comparison):
    c = comparison
    assert c["all_converged"]
    wing = rom.aero.standin_wing_rom()
    phi, omega = np.asarray(wing.phi), np.asarray(wing.omega)
    tip = phi[wing.dof_index("tip:z")]
    assert c["trim"]["rigid"]["tip_deflection_mm"] == [0.0, 0.0]
    for i in range(2):
        # linear-flexible: the trim deflection is the closed-form linear static solution of the trim's own load
        f_lin = np.asarray(c["trim"]["linear"]["dof_force_n"][i])
        q_closed = (f_lin @ phi) / omega**2
        assert c["trim"]["linear"]["tip_deflection_mm"][i] == pytest.approx(1e3 * tip @ q_closed, rel=1e-8)
        # nonlinear-flexible: the static ROM solution (Newton on omega^2 q + gamma(q) = phi^T f) of its load
        f_nl = np.asarray(c["trim"]["nonlinear"]["dof_force_n"][i])
        q_nl, res = rom.static_deflection(wing, f_nl)
        assert float(res) < 1e-8
        assert c["trim"]["nonlinear"]["tip_deflection_mm"][i] == pytest.approx(1e3 * float(tip @ q_nl), rel=1e-8)
        # the cubic hardens the wing: less tip deflection than the linear ROM under the same load
        q_lin_same = (f_nl @ phi) / omega**2
        assert c["trim"]["nonlinear"]["tip_deflection_mm"][i] < 1e3 * tip @ q_lin_same
    # all three carry the weight in level flight (1 g): body-axis load factor cos(alpha) within the trim tolerance
    for k in ("rigid", "linear", "nonlinear"):
        alpha = np.radians(c["trim"][k]["alpha_deg"])
        np.testing.assert_allclose(c["trim"][k]["load_factor"], np.cos(alpha), atol=1e-8)
    # the flexible wing washes out: less lift at the rigid wing's angle of attack, so it trims at a larger one;
    # the loss grows with dynamic pressure
    for k in ("linear", "nonlinear"):
        loss = c["flexible_minus_rigid"]["lift_change_at_fixed_alpha_percent"][k]
        assert loss[0] < 0 and loss[1] < loss[0]
        assert all(d > 0 for d in c["flexible_minus_rigid"]["trim_alpha_deg"][k])
    assert c["fixed_alpha"]["rigid"]["lift_ratio_to_rigid"] == [1.0, 1.0]


def _wing_with_range():
    wing = rom.aero.standin_wing_rom()
    f = np.zeros((1, wing.n_dofs))
    f[0, 1:] = 100.0  # 100 N on each load area
    q = (f @ np.asarray(wing.phi)) / np.asarray(wing.omega) ** 2
    return wing.with_meta(validity=validity_range(wing, q=q, forces=f, label="synthetic test")), q, f


def test_mission_and_gust_validity_ratios_against_a_known_range():
    wing, q_test, f_test = _wing_with_range()
    tip = np.asarray(wing.phi)[wing.dof_index("tip:z")]
    n = 5
    scale = np.linspace(0.2, 1.0, n)[:, None]
    for factor, verdict in ((0.9, "inside"), (2.0, "extrapolated")):
        q = factor * scale * q_test
        f = factor * scale * f_test
        res = SimpleNamespace(t=np.arange(1, n + 1) * 0.1, touchdown=np.zeros(4), landed=False, qw=q, dof_force=f,
                              wing_lift=f.sum(1), tip_z=q @ tip, load_factor=factor * scale[:, 0])
        v = rom.mission_validity(wing, res)
        assert v["verdict"] == verdict
        assert v["max_modal_amplitude_ratio"] == pytest.approx(factor, rel=1e-9)
        assert v["tip_deflection_ratio"] == pytest.approx(factor, rel=1e-9)
        assert v["area_load_ratio"] == pytest.approx(factor, rel=1e-9)
        assert v["equilibrium"]["exists"]
        sweep = {"q_max": q, "q_min": 0 * q, "dof_force_max": f, "dof_force_min": 0 * f, "dof_force_at_peak": f,
                 "converged": np.ones(n, bool), "max_load_factor": scale[:, 0], "max_tip_deflection_m": q @ tip}
        g = rom.gust_validity(wing, sweep)
        assert g["verdict"] == verdict and g["tip_deflection_ratio"] == pytest.approx(factor, rel=1e-9)
    # a ROM without an identified range is not judged
    res = SimpleNamespace(t=np.array([0.1]), touchdown=np.zeros(4), landed=False, qw=q_test, dof_force=f_test,
                          wing_lift=f_test.sum(1), tip_z=q_test @ tip, load_factor=np.ones(1))
    assert rom.mission_validity(rom.aero.standin_wing_rom(), res)["verdict"] == "unknown"
    with pytest.raises(ValueError, match="q_max"):
        rom.gust_validity(wing, {"converged": np.ones(1, bool)})
