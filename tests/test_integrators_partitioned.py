"""The partitioned engine (integrators.integrate_partitioned) against closed forms and finite differences."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import integrators as itg


class FirstOrderDrivesMode(itg.AbstractPartitionedTerm):
    """x' = -a x + b q,  q'' + 2 zeta omega q' + omega^2 q + k3 q^3 = c x (+ u on x' if controlled)."""

    omega: jax.Array
    zeta: jax.Array
    a: jax.Array
    b: jax.Array
    c: jax.Array
    k3: jax.Array

    def rate(self, t, x, q, v, controls, args):
        u = 0.0 if controls is None else controls
        return -self.a * x + self.b * q + u, None

    def modal_load(self, t, x, q, v, controls, aux, args):
        return self.c * x

    def gamma(self, q):
        return self.k3 * q**3


def _term(k3=0.0, b=2.0):
    return FirstOrderDrivesMode(jnp.array([5.0]), jnp.array([0.05]), jnp.asarray(1.0), jnp.asarray(b),
                                jnp.asarray(3.0), jnp.asarray(k3))


def _run(term, dt, n_steps, x0=1.0, controller=None, solver=None, adjoint=None):
    state0 = itg.partitioned_state(term, jnp.array([x0]), jnp.zeros(1), jnp.zeros(1), None)
    controller = itg.ConstantController(None) if controller is None else controller
    return itg.integrate_partitioned(term, solver, state0=state0, dt=dt, n_steps=n_steps, controller=controller,
                                     adjoint=adjoint)


def test_linear_two_way_coupling_converges_at_second_order_to_the_matrix_exponential():
    term = _term()
    a, b, c, w, z = 1.0, 2.0, 3.0, 5.0, 0.05
    # y = [x, q, q']: the whole linear system and its exact flow
    big = np.array([[-a, b, 0.0], [0.0, 0.0, 1.0], [c, -(w**2), -2 * z * w]])
    t_end = 2.0
    exact = scipy.linalg.expm(big * t_end) @ np.array([1.0, 0.0, 0.0])
    errors = []
    for n in (100, 200, 400):
        sol = jax.jit(lambda tm, n=n: _run(tm, t_end / n, n))(term)
        assert bool(jnp.all(sol.converged)) and sol.result == itg.RESULTS.successful
        end = np.array([float(sol.state.x[0]), float(sol.state.q[0]), float(sol.state.v[0])])
        errors.append(np.linalg.norm(end - exact) / np.linalg.norm(exact))
        # the records are the state after each step, the last one the end state
        np.testing.assert_array_equal(np.asarray(sol.records.q[-1]), np.asarray(sol.state.q))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 1e-3
    assert np.all((orders > 1.9) & (orders < 2.2)), (errors, orders)


class Proportional(itg.AbstractController):
    """u = -gain (x - target), held over the step; counts its steps; freezes once x reaches ``stop_at``."""

    gain: float
    target: float
    stop_at: float = np.inf

    def init(self, t0, state, args):
        return jnp.array(0, jnp.int32)

    def __call__(self, t, dt, state, count, args):
        return -self.gain * (state.x - self.target), count + 1

    def settle(self, t1, end, aux, before, after, args):
        return after, end.x[0] >= self.stop_at


class Integrator(itg.AbstractPartitionedTerm):
    """x' = u, no modes: RK4 is exact under the held control."""

    omega: jax.Array = eqx.field(default_factory=lambda: jnp.zeros((0,)))
    zeta: jax.Array = eqx.field(default_factory=lambda: jnp.zeros((0,)))

    def rate(self, t, x, q, v, controls, args):
        return controls, None

    def modal_load(self, t, x, q, v, controls, aux, args):
        return jnp.zeros((0,), x.dtype)


def _plant_run(controller, dt=0.1, n=40, progress=False):
    term = Integrator()
    state0 = itg.partitioned_state(term, jnp.array([0.0]), jnp.zeros(0), jnp.zeros(0), jnp.zeros(1))
    return itg.integrate_partitioned(term, state0=state0, dt=dt, n_steps=n, controller=controller, progress=progress)


def test_discrete_proportional_controller_follows_the_closed_form_geometric_response():
    gain, target, dt, n = 2.5, 1.5, 0.1, 40
    sol = _plant_run(Proportional(gain, target), dt, n)
    k = np.arange(1, n + 1)
    expected = target + (1.0 - gain * dt) ** k * (0.0 - target)  # x_k+1 - r = (1 - K dt)(x_k - r)
    np.testing.assert_allclose(np.asarray(sol.records.x[:, 0]), expected, rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(np.asarray(sol.controller_states), np.arange(n))  # the state before each step
    assert int(sol.controller_state) == n
    np.testing.assert_allclose(np.asarray(sol.ts), dt * k, rtol=1e-14)
    assert not bool(jnp.any(sol.frozen)) and int(sol.first_failure) == -1
    # the progress meter (a host callback) changes nothing
    np.testing.assert_array_equal(np.asarray(_plant_run(Proportional(gain, target), dt, n, progress=True).records.x),
                                  np.asarray(sol.records.x))


def test_freeze_rule_keeps_the_state_from_the_step_that_fires_it():
    gain, target, dt, n, level = 2.5, 1.5, 0.1, 40, 1.2
    sol = _plant_run(Proportional(gain, target, stop_at=level), dt, n)
    free = target + (1.0 - gain * dt) ** np.arange(n + 1) * (0.0 - target)
    fire = int(np.argmax(free[1:] >= level))  # the first step whose end reaches the level
    frozen = np.asarray(sol.frozen)
    assert not frozen[:fire].any() and frozen[fire:].all()
    x = np.asarray(sol.records.x[:, 0])
    np.testing.assert_allclose(x[:fire], free[1:fire + 1], rtol=1e-13)
    np.testing.assert_allclose(x[fire:], free[fire], rtol=1e-13)  # held at the start of the firing step
    assert int(sol.controller_state) == fire  # the controller state of the frozen steps is not taken either
    assert bool(jnp.all(sol.converged)) and sol.result == itg.RESULTS.successful


def test_vmap_over_cases_equals_single_runs():
    b = jnp.array([0.5, 2.0, 4.0])
    run = jax.jit(jax.vmap(lambda bb: _run(_term(k3=2e3, b=bb), 0.01, 150)))
    batch = run(b)
    for i in range(b.shape[0]):
        one = jax.jit(lambda bb: _run(_term(k3=2e3, b=bb), 0.01, 150))(b[i])
        np.testing.assert_allclose(np.asarray(batch.records.q[i]), np.asarray(one.records.q), rtol=1e-14, atol=1e-16)
        np.testing.assert_array_equal(np.asarray(batch.iterations[i]), np.asarray(one.iterations))
    assert int(jnp.max(batch.iterations)) >= 2  # the cubic restoring force makes every step a real Newton solve


def test_gradient_through_the_steps_matches_central_differences():
    def end_q(b, adjoint):
        return _run(_term(k3=2e3, b=b), 0.01, 150, adjoint=adjoint).state.q[0]

    b0, h = 2.0, 1e-5
    f = jax.jit(lambda b: end_q(b, None))
    fd = (float(f(b0 + h)) - float(f(b0 - h))) / (2 * h)
    g = float(jax.jit(jax.grad(lambda b: end_q(b, itg.CheckpointAdjoint(checkpoint=False))))(b0))
    g_remat = float(jax.jit(jax.grad(lambda b: end_q(b, itg.CheckpointAdjoint())))(b0))
    assert abs(fd) > 1e-4
    assert g == pytest.approx(fd, rel=1e-6)
    assert g_remat == pytest.approx(g, rel=1e-12)
    with pytest.raises(NotImplementedError, match="DiscreteAdjoint"):
        end_q(b0, itg.DiscreteAdjoint())


def test_a_step_that_does_not_converge_is_flagged_not_hidden():
    solver = itg.PartitionedCacciolaMuscolino(rtol=1e-15, atol=0.0, max_iterations=1)
    sol = _run(_term(k3=2e3), 0.01, 20, solver=solver)
    assert not bool(jnp.all(sol.converged))
    assert sol.result == itg.RESULTS.newton_not_converged
    assert int(sol.first_failure) == int(np.argmax(~np.asarray(sol.converged)))
    assert bool(jnp.all(jnp.isfinite(sol.records.q)))
    with pytest.raises(ValueError, match="n_steps"):
        _run(_term(), 0.01, 0)
    with pytest.raises(ValueError, match="dt"):
        _run(_term(), -0.01, 5)
    term = _term()
    wrong = itg.PartitionedState(jnp.zeros(1), jnp.zeros(2), jnp.zeros(2), jnp.zeros(2))
    with pytest.raises(ValueError, match="state0.q"):
        itg.integrate_partitioned(term, state0=wrong, dt=0.01, n_steps=3, controller=itg.ConstantController(None))


def test_cases_split_over_devices_equal_the_vmapped_run():
    gains = jnp.array([0.5, 1.0, 2.0, 3.0, 4.0])  # 5 cases: padded to a multiple of the device count

    def run(gain, _):
        return _plant_run(Proportional(gain, 1.5), 0.1, 20).records.x

    np.testing.assert_array_equal(np.asarray(itg.sharded_vmap(run)(gains, None)),
                                  np.asarray(jax.jit(jax.vmap(lambda g: run(g, None)))(gains)))
