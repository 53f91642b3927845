"""Issue 21 point 3: the mission's envelope flags and the checked static aeroelastic start on the catapult."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import rom
from rom.aero import PSF_PA


def _fake_result(t, airspeed, altitude, landed=True):
    n = t.size
    rb = np.zeros((n, 6))
    rb[:, 1] = altitude
    z = np.zeros(n)
    return rom.MissionResult(t=t, rb=rb, airspeed=airspeed, alpha=z, load_factor=z, wing_lift=z, wing_drag=z,
                             wing_moment=z, tip_z=z, tip_twist=z, root_moment=z, elevator=z, thrust=z,
                             phase=np.zeros(n, int), timer=z, iterations=np.zeros(n, int),
                             table_saturated=np.zeros(n, bool), converged=np.ones(n, bool), landed=np.array(landed),
                             touchdown=np.array([t[-1] - 1.0, 0.0, 0.0, 0.0]), crashed=np.array(False))


def test_mission_envelope_flags_legs_above_the_published_speed_and_the_table_range():
    t = np.arange(0.0, 10.0, 0.5)
    v = np.where(t < 5.0, 100.0, 150.0)  # 10 samples at 100 m/s, then 150 m/s (the last 2 after touchdown)
    res = _fake_result(t, v, 500.0)
    tables = rom.aero.naca4415_standin_tables(edge=("clamp", "clamp"))
    env = rom.mission_envelope(res, rom.Mission(), tables)
    assert env["published_max_speed_m_s"] == pytest.approx(370 / 3.6)  # seed 001: 370 km/h
    assert [leg["speed_m_s"] for leg in env["legs_beyond_published_max_speed"]] == [150.0]
    q150 = 0.5 * float(rom.isa_density(500.0)) * 150.0**2 / PSF_PA  # ~274 psf > 200 psf
    assert env["max_dynamic_pressure_psf"] == pytest.approx(q150, rel=1e-12)
    assert env["table_q_policy"] == "clamp" and env["table_q_range_psf"] == [0.0, 200.0]
    assert env["steps_beyond_table_q"] == 8  # 150 m/s samples up to touchdown at t = 8.5 s
    assert env["time_above_published_max_speed_s"] == pytest.approx(4.0)
    assert env["table_alpha_range_deg"] == [-12.0, 24.0] and env["steps_with_strips_beyond_table_alpha"] == 0
    saturated = eqx.tree_at(lambda r: r.table_saturated, res, np.asarray(t > 8.0))  # 8.5 s flown, 9 s after touchdown
    env = rom.mission_envelope(saturated, rom.Mission(), tables)
    assert env["steps_with_strips_beyond_table_alpha"] == 1
    assert env["time_with_strips_beyond_table_alpha_s"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="table_q_policy"):
        rom.flight_system(table_q_policy="silent")


def test_envelope_of_a_mission_whose_coupling_failed_covers_the_part_flown():
    """After a coupling failure the states are NaN (the mission is flagged, not landed): the envelope's maxima
    are those of the samples flown before it, finite numbers, not NaN (which crashed the report's format)."""
    t = np.arange(0.0, 10.0, 0.5)
    v = np.where(t < 6.0, 150.0, np.nan)  # failed at t = 6 s
    res = _fake_result(t, v, np.where(t < 6.0, 500.0, np.nan), landed=False)
    env = rom.mission_envelope(res, rom.Mission(), rom.aero.naca4415_standin_tables(edge=("clamp", "clamp")))
    q150 = 0.5 * float(rom.isa_density(500.0)) * 150.0**2 / PSF_PA
    assert env["max_dynamic_pressure_psf"] == pytest.approx(q150, rel=1e-12) and env["max_airspeed_m_s"] == 150.0
    assert env["steps_beyond_table_q"] == 12 and env["time_above_published_max_speed_s"] == pytest.approx(6.0)


def test_table_q_policy_error_names_the_leg_time_and_range():
    """fly_mission under table_q_policy 'error' refuses a mission beyond the q range with a named error (the CLI:
    exit 1, one line), not an opaque runtime error from inside the compiled scan."""
    from rom._aircraft import _refuse_beyond_table_q

    t = np.arange(0.0, 10.0, 0.5)
    res = _fake_result(t, np.where(t < 5.0, 100.0, 150.0), 500.0)
    res = eqx.tree_at(lambda r: r.phase, res, np.where(t < 5.0, 2, 4))
    tables = rom.aero.naca4415_standin_tables(edge=("error", "clamp"))
    with pytest.raises(rom.TableRangeError, match=r"0\.\.200 psf .* t = 5\.00 s in leg 5 of 9 \(hold 500 m at 150 m/s\)"):
        _refuse_beyond_table_q(res, tables)
    _refuse_beyond_table_q(_fake_result(t, np.full(t.size, 100.0), 500.0), tables)  # inside: no error
    assert issubclass(rom.TableRangeError, RuntimeError)  # the CLI's contract: a run failure, exit 1


@pytest.mark.slow  # ~30 s: compiles the Newton loop on the flight loads (the quick mission test checks the flag)
def test_static_aeroelastic_start_checks_its_residual():
    fs = rom.flight_system(table_q_policy="extrapolate")
    assert fs.tables.table.edge == ("extrapolate", "clamp")
    a0, v0 = np.radians(4.0), 50.0  # the catapult release state of fly_mission
    rb = jnp.array([0.0, 2.0, v0 * np.cos(a0), -v0 * np.sin(a0), np.radians(7.0), 0.0])
    sol = rom.static_aeroelastic_solution(fs, rb, 0.0, fs.aircraft.thrust_max_n)
    assert bool(sol.converged) and float(sol.residual) < 1e-6
    # the residual is that of the returned shape: equilibrium omega^2 q + gamma(q) = phi^T f(q)
    load = fs.loads(rb, sol.q, jnp.zeros_like(sol.q), 0.0, fs.aircraft.thrust_max_n).modal_load
    assert float(jnp.abs(fs.wing.static_force(sol.q) - load).max()) <= float(sol.residual) + 1e-12
    one = rom.static_aeroelastic_solution(fs, rb, 0.0, fs.aircraft.thrust_max_n, iterations=0)
    assert not bool(one.converged) and float(one.residual) > 1e3 * float(sol.residual)
