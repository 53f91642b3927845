"""The package's Levenberg-Marquardt (identification._least_squares): recovery, batching, failure handling."""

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
    r, J = jax.jit(lambda x: residuals_and_jacobian(decay, x, None))(th)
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


def test_bad_update_name():
    with pytest.raises(ValueError, match="update"):
        levenberg_marquardt(decay, TRUE, update="gauss")
