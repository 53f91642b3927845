"""integrators.newton_root: closed-form roots, implicit-function derivatives, damping, failures as RESULTS."""

import jax
import jax.numpy as jnp
import numpy as np

import integrators
from integrators import RESULTS


def _sqrt_system(x, a):
    return x**2 - a


def test_root_and_its_derivatives_match_the_closed_form():
    a = jnp.array([2.0, 9.0, 0.25])

    def root(a):
        return integrators.newton_root(_sqrt_system, jnp.ones(3), a, tol=1e-13, max_steps=40).value

    sol = integrators.newton_root(_sqrt_system, jnp.ones(3), a, tol=1e-13, max_steps=40)
    assert sol.converged and int(sol.iterations) < 10
    np.testing.assert_allclose(sol.value, np.sqrt(a), rtol=1e-15)
    # implicit-function derivative, forward and reverse: d sqrt(a) / da = 1 / (2 sqrt(a))
    np.testing.assert_allclose(jax.jacfwd(root)(a), np.diag(0.5 / np.sqrt(a)), rtol=1e-12)
    np.testing.assert_allclose(jax.grad(lambda a: jnp.sum(root(a)))(a), 0.5 / np.sqrt(a), rtol=1e-12)
    # a closed-form Jacobian gives the same root and derivative
    closed = dict(residual_and_jacobian=lambda x, a: (x**2 - a, jnp.diag(2 * x)))
    np.testing.assert_array_equal(
        integrators.newton_root(_sqrt_system, jnp.ones(3), a, tol=1e-13, max_steps=40, **closed).value, sol.value)


def test_damping_converges_where_plain_newton_diverges():
    # arctan: plain Newton from |x0| > 1.39 overshoots further each update; backtracking does not
    fn = lambda x, c: jnp.arctan(x - c)  # noqa: E731
    c = jnp.array([0.3])
    plain = integrators.newton_root(fn, jnp.array([2.5]), c, tol=1e-12, max_steps=12)
    damped = integrators.newton_root(fn, jnp.array([2.5]), c, tol=1e-12, max_steps=40,
                                     step_lengths=2.0 ** -np.arange(8))
    assert plain.result == RESULTS.root_not_converged and not plain.converged
    assert damped.converged
    np.testing.assert_allclose(damped.value, c, atol=1e-12)
    g = jax.grad(lambda c: integrators.newton_root(fn, jnp.array([2.5]), c, tol=1e-12, max_steps=40,
                                                   step_lengths=2.0 ** -np.arange(8)).value[0])(c)
    np.testing.assert_allclose(g, [1.0], rtol=1e-10)


def test_no_root_is_reported_not_nan():
    # x^2 + 1 = 0 has no real root: the damped iteration stalls at the minimum of |R| and says so
    sol = integrators.newton_root(lambda x, c: x**2 + c, jnp.array([0.7]), jnp.array([1.0]), tol=1e-12,
                                  max_steps=60, step_lengths=2.0 ** -np.arange(12))
    assert sol.result in (RESULTS.root_stalled, RESULTS.root_not_converged)
    assert not sol.converged and np.all(np.isfinite(sol.value)) and float(sol.residual) >= 1.0
    # it keeps its last iterate instead of taking the update it rejected
    r_last = float(sol.value[0] ** 2 + 1.0)
    np.testing.assert_allclose(r_last, float(sol.residual), rtol=1e-12)


def test_batched_under_vmap():
    a = jnp.linspace(0.5, 4.0, 7)
    out = jax.vmap(lambda a: integrators.newton_root(_sqrt_system, jnp.ones(1), a[None], tol=1e-13,
                                                     max_steps=40))(a)
    np.testing.assert_allclose(out.value[:, 0], np.sqrt(a), rtol=1e-15)
    assert bool(jnp.all(out.result == RESULTS.successful))
