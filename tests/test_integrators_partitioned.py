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


def _observed_orders(solver, steps):
    """Relative end-state errors of the two-way linear system against its matrix exponential, and the orders."""
    term = _term()
    a, b, c, w, z = 1.0, 2.0, 3.0, 5.0, 0.05
    # y = [x, q, q']: the whole linear system and its exact flow
    big = np.array([[-a, b, 0.0], [0.0, 0.0, 1.0], [c, -(w**2), -2 * z * w]])
    t_end = 2.0
    exact = scipy.linalg.expm(big * t_end) @ np.array([1.0, 0.0, 0.0])
    errors = []
    for n in steps:
        sol = jax.jit(lambda tm, n=n: _run(tm, t_end / n, n, solver=solver))(term)
        assert bool(jnp.all(sol.converged)) and sol.result == itg.RESULTS.successful
        if isinstance(solver, itg.PartitionedETDRK4):
            assert not bool(jnp.any(sol.iterations))  # explicit: no iterations
        end = np.array([float(sol.state.x[0]), float(sol.state.q[0]), float(sol.state.v[0])])
        errors.append(np.linalg.norm(end - exact) / np.linalg.norm(exact))
        # the records are the state after each step, the last one the end state
        np.testing.assert_array_equal(np.asarray(sol.records.q[-1]), np.asarray(sol.state.q))
    return np.array(errors), np.log2(np.array(errors[:-1]) / np.array(errors[1:]))


def test_linear_two_way_coupling_converges_at_second_order_to_the_matrix_exponential():
    errors, orders = _observed_orders(itg.PartitionedCacciolaMuscolino(), (100, 200, 400))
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
    with pytest.raises(ValueError, match="store_substeps"):
        _run(term, 0.01, 5, adjoint=itg.DiscreteAdjoint(store_substeps=True))
    with pytest.raises(TypeError, match="solver"):
        _run(term, 0.01, 5, solver=itg.ETDRK4())


def test_cases_split_over_devices_equal_the_vmapped_run():
    gains = jnp.array([0.5, 1.0, 2.0, 3.0, 4.0])  # 5 cases: padded to a multiple of the device count

    def run(gain, _):
        return _plant_run(Proportional(gain, 1.5), 0.1, 20).records.x

    np.testing.assert_array_equal(np.asarray(itg.sharded_vmap(run)(gains, None)),
                                  np.asarray(jax.jit(jax.vmap(lambda g: run(g, None)))(gains)))


def test_etdrk4_on_the_two_way_linear_system_converges_at_fourth_order_to_the_matrix_exponential():
    errors, orders = _observed_orders(itg.PartitionedETDRK4(), (25, 50, 100))
    assert errors[-1] < 3e-8
    assert np.all((orders > 3.8) & (orders < 4.2)), (errors, orders)


class PlusIntegral(itg.AbstractController):
    """u = -gain x - ki * integral of x (a float controller state); freezes once q reaches ``stop_at``."""

    gain: jax.Array
    ki: float = 0.1
    stop_at: float = np.inf

    def init(self, t0, state, args):
        return jnp.zeros((), state.x.dtype)

    def __call__(self, t, dt, state, integral, args):
        return -self.gain * state.x - self.ki * integral, integral + dt * state.x[0]

    def settle(self, t1, end, aux, before, after, args):
        return after, end.q[0] >= self.stop_at


SOLVERS = [pytest.param(itg.PartitionedCacciolaMuscolino(), id="cacciola_muscolino"),
           pytest.param(itg.PartitionedETDRK4(), id="etdrk4")]


@pytest.mark.parametrize("solver", SOLVERS)
def test_discrete_adjoint_matches_central_differences_and_the_checkpoint_adjoint(solver):
    """Through the controller (its gain, its float state), the term and the start; 149 steps (prime): the reverse
    pass's 12 blocks of 13 steps end in 7 padded ones."""
    def objective(params, adjoint):
        b, gain, x0 = params
        sol = _run(_term(k3=2e3, b=b), 0.01, 149, x0=x0, controller=PlusIntegral(gain), solver=solver,
                   adjoint=adjoint)
        return (sol.state.q[0] + 0.01 * jnp.sum(sol.records.x ** 2) + 0.01 * jnp.sum(sol.records.v)
                + sol.controller_state + 0.01 * jnp.sum(sol.controller_states))

    p0 = (jnp.asarray(2.0), jnp.asarray(0.7), jnp.asarray(1.0))
    f = jax.jit(lambda p: objective(p, None))
    h = 1e-5
    fd = [(float(f(tuple(x + h * (i == j) for j, x in enumerate(p0)))) -
           float(f(tuple(x - h * (i == j) for j, x in enumerate(p0))))) / (2 * h) for i in range(3)]
    g_disc = jax.jit(jax.grad(lambda p: objective(p, itg.DiscreteAdjoint())))(p0)
    g_ckpt = jax.jit(jax.grad(lambda p: objective(p, itg.CheckpointAdjoint())))(p0)
    assert min(abs(x) for x in fd) > 1e-3
    for d, c, fdi in zip(g_disc, g_ckpt, fd):
        assert float(d) == pytest.approx(fdi, rel=1e-6)
        assert float(d) == pytest.approx(float(c), rel=1e-9)
    # the forward values are those of the run without derivatives (up to the sums' rounding)
    assert float(jax.jit(lambda p: objective(p, itg.DiscreteAdjoint()))(p0)) == pytest.approx(float(f(p0)), rel=1e-14)


def test_a_frozen_run_has_the_gradient_of_the_state_it_froze_in():
    """Frozen at the step where q first reaches the level: the end state is the start of that step, and so are
    its derivatives by the discrete adjoint (those of the run of exactly that many steps, unfrozen).  120 steps:
    12 blocks of 10, no padding."""
    level, n = 0.1, 120

    def end_state(b, n_steps, stop_at, adjoint):
        sol = _run(_term(k3=2e3, b=b), 0.01, n_steps, controller=PlusIntegral(jnp.asarray(0.3), stop_at=stop_at),
                   adjoint=adjoint)
        return sol.state.x[0] + 2.0 * sol.state.q[0] + 0.1 * sol.state.v[0], sol.frozen

    b0 = jnp.asarray(2.0)
    held, frozen = jax.jit(jax.grad(lambda b: end_state(b, n, level, itg.DiscreteAdjoint()), has_aux=True))(b0)
    frozen = np.asarray(frozen)
    fire = int(np.argmax(frozen))
    assert 10 < fire < n - 10 and frozen[fire:].all() and not frozen[:fire].any()
    free = jax.jit(jax.grad(lambda b: end_state(b, fire, np.inf, itg.CheckpointAdjoint())[0]))(b0)
    assert float(held) == pytest.approx(float(free), rel=1e-9)
    assert abs(float(free)) > 1e-3
