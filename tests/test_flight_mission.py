"""The seed-001 mission flown by the autopilot with the coupled nonlinear wing (quick legs; full run is slow)."""

import jax
import numpy as np
import pytest

import rom


def _check(res, mission, tol_h=20.0, tol_v=3.0):
    holds = rom.hold_errors(res, mission)
    for leg in holds.values():
        assert leg["reached"]
        assert leg["altitude_error_m"] <= tol_h, holds
        assert leg["speed_error_m_s"] <= tol_v, holds
    assert bool(res.landed) and not bool(res.crashed)
    assert -res.touchdown[1] < 3.0  # sink rate at touchdown, m/s
    assert bool(np.all(res.converged))
    assert int(np.max(res.iterations)) < 30
    # the wing's static aeroelastic start on the rail: Newton's residual is checked and reported
    assert bool(res.catapult_static_converged) and float(res.catapult_static_residual) < 1e-6
    return holds


def test_quick_mission_is_flown_with_the_nonlinear_wing():
    mission = rom.Mission(hold_s=25.0, settle_s=12.0)
    res = jax.tree.map(np.asarray, rom.fly_mission(rom.flight_system(), mission, dt=0.025))
    _check(res, mission)
    alive = res.t <= res.touchdown[0]
    lift = res.wing_lift[alive]
    assert 1000.0 < lift.max() < 2000.0  # pull-ups exceed the 800 N onset of nonlinearity
    assert 0.04 < np.max(res.tip_z[alive]) < 0.15
    # all phases visited in order
    assert list(np.unique(res.phase)) == list(range(9))
    # the 150 m/s leg is above the published 370 km/h and beyond the tables' 200 psf: flagged
    env = rom.mission_envelope(res, mission, rom.flight_system().tables)
    assert [leg["speed_m_s"] for leg in env["legs_beyond_published_max_speed"]] == [150.0]
    assert env["max_dynamic_pressure_psf"] > 250.0 and env["steps_beyond_table_q"] > 0


@pytest.mark.slow
def test_full_mission_nonlinear_linear_rigid():
    from rom.cli import flight

    results, summary, mission = flight.study(quick=False, log=lambda *_: None)
    for label, res in results.items():
        _check(res, mission)
    nl, li = summary["variants"]["nonlinear wing ROM"], summary["variants"]["linear wing ROM"]
    # the hardening wing deflects less than the linear one, most above the 800 N onset
    assert nl["max_tip_deflection_mm"] < li["max_tip_deflection_mm"]
    cmp_ = summary["nonlinear_vs_linear"]
    assert cmp_["lift_above_800n"]["mean_tip_difference_mm"] > cmp_["lift_below_800n"]["mean_tip_difference_mm"]


@pytest.mark.slow
def test_quick_mission_flown_with_etdrk4_agrees_with_the_coupled_newton_step():
    """A consistency check between two of our solvers (no reference solution): the explicit ETDRK4 step and the
    Cacciola-Muscolino step with its coupling Newton fly the quick mission alike at a step where the explicit
    one is stable (the wing's aerodynamic damping reaches ~700 1/s at 150 m/s: RK4's region needs dt < ~4 ms)."""
    mission = rom.Mission(hold_s=25.0, settle_s=12.0)
    sys_ = rom.flight_system()
    cm = jax.tree.map(np.asarray, rom.fly_mission(sys_, mission, dt=0.0025))
    et = jax.tree.map(np.asarray, rom.fly_mission(sys_, mission, dt=0.0025, solver="etdrk4"))
    _check(cm, mission)
    _check(et, mission)
    assert int(np.max(et.iterations)) == 0  # explicit
    # measured (Dec 2026): the same touchdown step, 3e-5 m, 2e-6 m/s, 2e-5 of the peak tip deflection apart
    assert abs(float(et.touchdown[0]) - float(cm.touchdown[0])) <= 0.0025
    alive = cm.t <= min(cm.touchdown[0], et.touchdown[0]) - 1.0
    assert np.max(np.abs(et.rb[alive, 1] - cm.rb[alive, 1])) < 1e-3  # altitude, m
    assert np.max(np.abs(et.airspeed[alive] - cm.airspeed[alive])) < 1e-4  # m/s
    tip = np.max(np.abs(cm.tip_z[alive]))
    assert np.max(np.abs(et.tip_z[alive] - cm.tip_z[alive])) < 1e-3 * tip
    # at the mission's usual 25 ms step the explicit step is unstable, and says so
    bad = jax.tree.map(np.asarray, rom.fly_mission(sys_, rom.Mission(hold_s=25.0, settle_s=12.0), dt=0.025,
                                                   solver="etdrk4", duration=2.0))
    assert not bool(np.all(bad.converged))
