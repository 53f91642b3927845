"""The package's one Levenberg-Marquardt (identification._least_squares): recovery, batching, failure handling,
and its two loops (traced while loop and host loop) taking the same steps."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import identification  # noqa: F401  (x64)
from identification._least_squares import levenberg_marquardt, residuals_and_jacobian

T = jnp.linspace(0.0, 3.0, 200)
TRUE = jnp.array([2.0, 1.3, 0.5])
Y = TRUE[0] * jnp.exp(-TRUE[1] * T) + TRUE[2]


def decay(theta, args):
    return theta[0] * jnp.exp(-theta[1] * T) + theta[2] - Y


@pytest.mark.parametrize("update", ["marquardt", "nielsen"])
def test_recovers_an_exponential_decay(update):
    res = jax.jit(lambda th: levenberg_marquardt(decay, th, update=update, max_steps=100))(jnp.array([1.0, 0.5, 0.0]))
    assert bool(res.converged)
    np.testing.assert_allclose(res.theta, TRUE, rtol=1e-8)
    assert float(res.cost) < 1e-20


def test_vmap_over_starts_and_tolerances():
    starts = jnp.array([[1.0, 0.5, 0.0], [3.0, 2.0, 1.0], [0.5, 3.0, -1.0]])
    res = jax.jit(jax.vmap(lambda th: levenberg_marquardt(decay, th, max_steps=60)))(starts)
    np.testing.assert_allclose(res.theta, np.tile(TRUE, (3, 1)), rtol=1e-7)
    # a gradient tolerance stops earlier, at a point still close to the optimum
    early = jax.jit(lambda th: levenberg_marquardt(decay, th, gtol=1e-6, patience=1, max_steps=60))(starts[0])
    assert bool(early.converged) and int(early.steps) <= int(res.steps[0])
    np.testing.assert_allclose(early.theta, TRUE, rtol=1e-5)


def test_jacobian_is_forward_mode_exact():
    th = jnp.array([1.5, 0.7, 0.1])
    r, J, aux = jax.jit(lambda x: residuals_and_jacobian(decay, x, None))(th)
    assert aux is None
    h = 1e-6
    fd = jax.jit(jax.vmap(lambda e: (decay(th + h * e, None) - decay(th - h * e, None)) / (2 * h)))(jnp.eye(3)).T
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(r, decay(th, None))


def test_non_finite_residual_is_a_rejected_step():
    # the residual is NaN for theta[1] < 0 (a "failed inner solve"): the fit must stay in the valid region
    def guarded(theta, args):
        return jnp.where(theta[1] > 0, decay(theta, args), jnp.nan)

    res = jax.jit(lambda th: levenberg_marquardt(guarded, th, max_steps=200))(jnp.array([1.0, 0.05, 0.0]))
    assert bool(jnp.all(jnp.isfinite(res.theta))) and float(res.theta[1]) > 0
    np.testing.assert_allclose(res.theta, TRUE, rtol=1e-6)


def test_bad_option_names():
    with pytest.raises(ValueError, match="update"):
        levenberg_marquardt(decay, TRUE, update="gauss")
    with pytest.raises(ValueError, match="scaling"):
        levenberg_marquardt(decay, TRUE, scaling="none")
    with pytest.raises(ValueError, match="loop"):
        levenberg_marquardt(decay, TRUE, loop="python")


def decay_with_prediction(theta, args):
    return decay(theta, args), {"amplitude_at_1s": theta[0] * jnp.exp(-theta[1]) + theta[2]}


@pytest.mark.parametrize("scaling", ["marquardt", "identity"])
@pytest.mark.parametrize("update", ["marquardt", "nielsen"])
def test_host_loop_takes_the_same_steps_as_the_while_loop(update, scaling):
    # the same rules in two drivers: same iterates, so the same end point, step count and cost
    start = jnp.array([3.0, 2.0, 1.0])
    opts = dict(update=update, scaling=scaling, relative_damping=scaling == "identity", max_steps=80, xtol=1e-13)
    traced = jax.jit(lambda th: levenberg_marquardt(decay_with_prediction, th, has_aux=True, **opts))(start)
    host = levenberg_marquardt(decay_with_prediction, start, has_aux=True, loop="host", **opts)
    assert bool(host.converged) and bool(traced.converged)
    assert int(host.steps) == int(traced.steps)
    np.testing.assert_allclose(host.theta, TRUE, rtol=1e-8)
    np.testing.assert_allclose(host.theta, traced.theta, rtol=1e-12)
    np.testing.assert_allclose(host.aux["amplitude_at_1s"], TRUE[0] * np.exp(-TRUE[1]) + TRUE[2], rtol=1e-8)
    np.testing.assert_allclose(host.jacobian, residuals_and_jacobian(decay, host.theta, None)[1], rtol=1e-12)
    # the traced loop carries (r, J, aux) of the accepted point: they are those at its theta too
    r_end, J_end, _ = residuals_and_jacobian(decay, traced.theta, None)
    np.testing.assert_allclose(traced.jacobian, J_end, rtol=1e-12)
    np.testing.assert_allclose(traced.residuals, r_end, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(traced.aux["amplitude_at_1s"], host.aux["amplitude_at_1s"], rtol=1e-12)
    assert float(traced.initial_cost) == pytest.approx(float(host.initial_cost), rel=1e-12)
    assert float(host.initial_cost) == pytest.approx(float(jnp.sum(decay(start, None) ** 2)), rel=1e-12)


@pytest.mark.parametrize("loop", ["while", "host"])
def test_a_start_without_a_finite_cost_is_reported_not_converged(loop):
    def guarded(theta, args):
        return jnp.where(theta[1] > 0, decay(theta, args), jnp.inf)

    fit = levenberg_marquardt(guarded, jnp.array([1.0, -0.5, 0.0]), loop=loop, max_steps=50)
    assert not bool(fit.converged) and int(fit.steps) == 0
    assert not np.isfinite(float(fit.cost))


def test_lanes_without_steps_return_their_start_evaluated():
    # padding lanes of a batched call take max_steps=0: they must end at their start with its residuals,
    # Jacobian and cost, while the other lanes of the same vmapped loop run on to the optimum
    starts = jnp.array([[1.0, 0.5, 0.0], [3.0, 2.0, 1.0]])
    res = jax.jit(jax.vmap(lambda th, ms: levenberg_marquardt(decay, th, max_steps=ms)))(starts, jnp.array([60, 0]))
    np.testing.assert_allclose(res.theta[0], TRUE, rtol=1e-7)
    assert int(res.steps[0]) > 0 and bool(res.converged[0])
    assert int(res.steps[1]) == 0 and not bool(res.converged[1])
    np.testing.assert_array_equal(res.theta[1], starts[1])
    r1, J1, _ = residuals_and_jacobian(decay, starts[1], None)
    np.testing.assert_allclose(res.residuals[1], r1, rtol=1e-13)
    np.testing.assert_allclose(res.jacobian[1], J1, rtol=1e-13)
    cost1 = float(jnp.sum(r1**2))
    assert float(res.cost[1]) == pytest.approx(cost1, rel=1e-13)
    assert float(res.initial_cost[1]) == pytest.approx(cost1, rel=1e-13)
