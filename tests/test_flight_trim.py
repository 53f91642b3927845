"""Trim of the rigid and flexible UAV, the static aeroelastic wing, and the coupled step at equilibrium."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import integrators as itg
import rom
from rom._aircraft import ControlInputs, FlightSystem, flight_start

FLEX = rom.flight_system()
RIGID = rom.flight_system(rigid=True)
trim = eqx.filter_jit(rom.trim)


@pytest.fixture(scope="module")
def trims():
    return {"rigid": trim(RIGID, 100.0, 1000.0), "flexible": trim(FLEX, 100.0, 1000.0)}


def test_level_flight_at_100_m_s_is_an_equilibrium(trims):
    for name, tr in trims.items():
        assert bool(tr.converged), name
        assert float(tr.residual_accel_g) < 1e-6, name
        assert -5.0 < np.degrees(float(tr.alpha)) < 5.0
        assert 0.0 < float(tr.thrust) < RIGID.aircraft.thrust_max_n
        # the weight is carried: body-axis load factor n_z = cos(theta) = cos(alpha)
        assert float(tr.loads.load_factor) == pytest.approx(np.cos(float(tr.alpha)), abs=1e-9)  # body axis
    # the flexible wing washes out (nose-down twist) and bends up
    tip = float(FLEX.tip_deflection(trims["flexible"].qw))
    assert 0.03 < tip < 0.1


def test_trim_deflection_is_the_static_rom_solution_under_the_same_load(trims):
    tr = trims["flexible"]
    q_static, res = rom.static_deflection(FLEX.wing, tr.loads.dof_force)
    assert float(res) < 1e-8
    np.testing.assert_allclose(np.asarray(q_static), np.asarray(tr.qw), rtol=1e-9, atol=1e-12)
    # and the nonlinearity matters at this load: the linear ROM bends further
    q_lin = tr.loads.modal_load / FLEX.wing.omega**2
    assert float(FLEX.tip_deflection(q_lin)) > 1.05 * float(FLEX.tip_deflection(tr.qw))


class HeldAircraft(itg.AbstractPartitionedTerm):
    """The flight system with the aircraft held in its state (a wind-tunnel mount): only the wing moves."""

    system: FlightSystem

    @property
    def omega(self):
        return self.system.omega

    @property
    def zeta(self):
        return self.system.zeta

    def gamma(self, q):
        return self.system.gamma(q)

    def rate(self, t, x, q, v, controls, args):
        dx, loads = self.system.rate(t, x, q, v, controls, args)
        return jnp.zeros_like(dx), loads

    def modal_load(self, t, x, q, v, controls, aux, args):
        return self.system.modal_load(t, x, q, v, controls, aux, args)

    def record(self, t, state, aux, controls, args):
        return self.system.record(t, state, aux, controls, args)


def test_coupled_steps_from_trim_stay_in_trim_and_wing_settles_to_static_shape(trims):
    tr = trims["flexible"]
    dt = 0.01
    controls = ControlInputs(tr.elevator, tr.thrust)

    @eqx.filter_jit
    def run(term, qw0, n):
        # one coupling Jacobian for the whole run (a chord Newton: only its speed depends on it)
        sol = itg.integrate_partitioned(term, FLEX.coupling_solver(jacobian_every=n),
                                        state0=flight_start(term, tr.rb, qw0, controls), dt=dt, n_steps=n,
                                        controller=itg.ConstantController(controls))
        return sol.state, (sol.records.tip_z, sol.iterations, sol.converged)

    # 1) free aircraft started in trim: nothing moves
    st, (tip, it, conv) = run(FLEX, tr.qw, 100)
    assert bool(jnp.all(conv)) and int(jnp.max(it)) <= 3
    assert abs(float(st.x[1]) - 1000.0) < 1e-6 and abs(float(st.x[3] - tr.rb[3])) < 1e-7
    np.testing.assert_allclose(np.asarray(tip), float(FLEX.tip_deflection(tr.qw)), atol=1e-9)
    # 2) aircraft held in the trim state, wing released from its jig shape: it settles on the static solution
    st, (tip, it, conv) = run(HeldAircraft(FLEX), jnp.zeros(FLEX.n_modes), 300)
    np.testing.assert_array_equal(np.asarray(st.x), np.asarray(tr.rb))
    assert bool(jnp.all(conv)) and int(jnp.max(it)) < FLEX.max_coupling_iterations
    assert float(tip[-1]) == pytest.approx(float(FLEX.tip_deflection(tr.qw)), rel=1e-4)


def test_bad_speeds_are_rejected():
    with pytest.raises(ValueError, match="speed"):
        rom.trim(RIGID, -10.0, 1000.0)
    with pytest.raises(ValueError, match="speed"):
        rom.Mission(speeds_m_s=(100.0, -150.0, 100.0))
    with pytest.raises(ValueError, match="dt"):
        rom.fly_mission(RIGID, dt=0.0)
