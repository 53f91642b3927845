"""CoupledETDRK4, the explicit step of integrate_coupled: against the closed form, its order, its adjoints
against central differences (CheckpointAdjoint in the slow tests), a step outside RK4's region flagged (the
drop rig under both coupled solvers: tests/test_drop_physics.py::test_scheme_is_second_order_from_touchdown).

The closed form: a rigid mass on a spring to one mode (q'' + 2 zeta omega q' + omega^2 q = k (z - q)), a linear
first-order system whose exact solution is the matrix exponential (scipy.linalg.expm).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from test_integrators_coupled_adjoint import Q0, LoadedOscillator, central_differences

import integrators as itg
import rom

MASS, K_LINK, OMEGA, ZETA = 2.0, 400.0, 30.0, 0.02


class MassOnMode(itg.AbstractCoupledTerm):
    """A mass on a linear spring to one mode; the spring's force is N (rigid row divided by the mass)."""

    omega: jax.Array
    zeta: jax.Array
    n_rigid = property(lambda self: 1)

    def residual(self, t, end, coeffs, args):
        link = K_LINK * (end.z[0] - end.q[0])
        return jnp.stack([end.zdd[0] + link / MASS, end.n[0] - link])


def run_linear(solver, dt, duration=0.2):
    term = MassOnMode(jnp.array([OMEGA]), jnp.array([ZETA]))
    zero = jnp.zeros(1)
    start, _ = itg.consistent_state(term, itg.CoupledState(jnp.array([0.01]), jnp.array([0.3]), zero, zero, zero,
                                                           zero), dt=dt)
    n = int(round(duration / dt))
    end, _, _, flags = itg.integrate_coupled(term, solver, state0=start, dt=dt, n_saves=n, save_every=1)
    assert bool(flags.ok)
    return np.array([end.z[0], end.zd[0], end.q[0], end.v[0]])


def exact_linear(duration=0.2):
    # x = (z, z', q, q'): z'' = -k (z - q) / M, q'' = -2 zeta omega q' - omega^2 q + k (z - q)
    a = np.array([[0, 1, 0, 0], [-K_LINK / MASS, 0, K_LINK / MASS, 0], [0, 0, 0, 1],
                  [K_LINK, 0, -OMEGA**2 - K_LINK, -2 * ZETA * OMEGA]])
    return scipy.linalg.expm(a * duration) @ np.array([0.01, 0.3, 0.0, 0.0])


def test_explicit_coupled_step_converges_at_order_four_to_the_matrix_exponential():
    exact = exact_linear()
    errors = [np.max(np.abs(run_linear(itg.CoupledETDRK4(rtol=1e-13), dt) - exact)) for dt in (4e-3, 2e-3, 1e-3)]
    np.testing.assert_allclose(np.log2(np.array(errors[:-1]) / np.array(errors[1:])), 4.0, atol=0.15)
    # (CM's order 2 on this system is measured in the same way at 2.00; its error at 1 ms here:)
    assert errors[-1] < 1e-3 * np.max(np.abs(run_linear(itg.CoupledCacciolaMuscolino(rtol=1e-13), 1e-3) - exact))


def oscillator_loss(params, adjoint):
    """The nonlinear oscillator of the adjoint tests (cubic link, a load in ``args``, a start time) under ETDRK4."""
    amplitude, frequency, t0, k_link, omega = params
    term = LoadedOscillator(omega[None], jnp.array([0.02]), jnp.array(2.0), k_link)
    zero = jnp.zeros((1,))
    args = {"amplitude": amplitude, "frequency": frequency}
    start, _ = itg.consistent_state(term, itg.CoupledState(jnp.array([0.01]), zero, zero, zero, zero, zero),
                                    dt=1e-3, t=t0, args=args)
    _, _, rec, flags = itg.integrate_coupled(
        term, itg.CoupledETDRK4(rtol=1e-12), state0=start, dt=1e-3, n_saves=40, save_every=5, t0=t0, args=args,
        record=lambda s, o: s.z[0] - s.q[0], adjoint=adjoint)
    return jnp.mean(rec**2), flags


OSCILLATOR_STEPS = (1e-4, 1e-5, 1e-6, 1e-3, 1e-5)  # central-difference steps of the five parameters


@pytest.fixture(scope="module")
def oscillator_differences():
    loss_and_flags = jax.jit(lambda p: oscillator_loss(p, None))
    assert bool(loss_and_flags(Q0)[1].ok)
    fd = central_differences(lambda p: loss_and_flags(p)[0], Q0, OSCILLATOR_STEPS)
    assert np.all(np.abs(fd) > 0)
    return fd


def test_discrete_adjoint_of_the_explicit_coupled_step_matches_central_differences(oscillator_differences):
    """The replayed stored solves (``replayed_step``) and their implicit-function VJPs (``solved_step``); the
    re-run of each block's steps instead of the stored solves is the solver's ``step`` again (its drop run: slow
    tests)."""
    grad = np.array(jax.jit(jax.grad(lambda p: oscillator_loss(p, itg.DiscreteAdjoint(store_substeps=True))[0]))(Q0))
    np.testing.assert_allclose(grad, oscillator_differences, rtol=1e-6)


@pytest.mark.slow  # ~10 s more of tracing and compiling: autodiff through the four stage solves of each step
def test_checkpoint_adjoint_of_the_explicit_coupled_step_matches_the_discrete_one(oscillator_differences):
    grads = [np.array(jax.jit(jax.grad(lambda p, a=a: oscillator_loss(p, a)[0]))(Q0))
             for a in (itg.CheckpointAdjoint(), itg.DiscreteAdjoint())]
    np.testing.assert_allclose(grads[0], oscillator_differences, rtol=1e-6)
    np.testing.assert_allclose(grads[1], grads[0], rtol=1e-9)


def test_a_step_outside_the_explicit_region_is_flagged_not_nan():
    term = MassOnMode(jnp.array([OMEGA]), jnp.array([ZETA]))  # the link's rate sqrt(k/M) ~ 14 rad/s ... and
    zero = jnp.zeros(1)
    start, _ = itg.consistent_state(term, itg.CoupledState(jnp.array([0.01]), zero, zero, zero, zero, zero), dt=0.5)
    # ... the mode's stiffened rate sqrt(omega^2 + k) ~ 36 rad/s: dt = 0.5 s is far outside RK4's region
    _, _, _, flags = itg.integrate_coupled(term, itg.CoupledETDRK4(), state0=start, dt=0.5, n_saves=400, save_every=1)
    assert not bool(flags.ok)
    assert int(flags.first_failure) > 0
    with pytest.raises(TypeError, match="AbstractCoupledSolver"):
        itg.integrate_coupled(term, itg.ETDRK4(), state0=start, dt=1e-3, n_saves=2, save_every=1)
    with pytest.raises(ValueError, match="solver must be one of"):
        rom.DropSettings(solver="rk45")
