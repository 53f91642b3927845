"""State terms: forces of q' and internal states z stepped by ETDRK4 through integrators.integrate.

References: the classical RK4 amplification factor (closed form) for a decoupled internal state,
the exact transition-matrix solution of the linear system an extra viscous force makes, separate
runs for restarted records, central finite differences for gradients.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import integrators as itg

OMEGA = jnp.array([2 * np.pi * 2.0, 2 * np.pi * 9.0])
ZETA = jnp.array([0.02, 0.05])


def _loads(n, dt):
    t = np.arange(n) * dt
    return jnp.asarray(np.stack([np.sin(2 * np.pi * 1.3 * t), 0.5 * np.cos(2 * np.pi * 4.1 * t)], 1) * 40.0)


def test_internal_state_steps_with_the_classical_rk4_factor():
    """z' = lam z alone: after n steps z0 R(h lam)^n, R = 1 + x + x^2/2 + x^3/6 + x^4/24 (RK4's factor)."""
    lam = -7.0
    term = itg.StateTerm(OMEGA, ZETA, lambda t, q, v, z, p, a: (p, lam * z), internal=1)
    dt, n = 0.01, 200
    sol = itg.integrate(term, itg.ETDRK4(), loads=jnp.zeros((n, 2)), dt_save=dt, z0=jnp.array([1.5]))
    x = dt * lam
    factor = 1 + x + x**2 / 2 + x**3 / 6 + x**4 / 24
    want = 1.5 * factor ** np.arange(n)
    np.testing.assert_allclose(np.asarray(sol.z[:, 0]), want, rtol=1e-13)
    assert float(jnp.abs(sol.q).max()) == 0.0  # no load, no coupling: the modes stay at rest


def test_modal_term_and_its_state_form_agree_exactly():
    """A modal term through ETDRK4 and the same force written as a state term: the same numbers."""

    def force(t, q, a):
        return -3e4 * q**3

    loads, dt = _loads(400, 0.005), 0.005
    a = itg.integrate(itg.ModalTerm(OMEGA, ZETA, force), itg.ETDRK4(), loads=loads, dt_save=dt, substeps=2)
    b = itg.integrate(itg.StateTerm(OMEGA, ZETA, lambda t, q, v, z, p, args: (p + force(t, q, args), z)),
                      itg.ETDRK4(), loads=loads, dt_save=dt, substeps=2)
    np.testing.assert_array_equal(np.asarray(a.q), np.asarray(b.q))
    assert a.z is None and b.z.shape == (400, 0)


def test_velocity_force_converges_at_fourth_order_to_the_exact_linear_response():
    """An extra viscous force -c q' as a state term vs the exact step of the system with that damping added."""
    c = jnp.array([1.5, 4.0])
    term = itg.StateTerm(OMEGA, ZETA, lambda t, q, v, z, p, a: (p - c * v, z))
    exact_term = itg.LinearModalTerm(OMEGA, ZETA + c / (2 * OMEGA))
    dt_save, n = 0.02, 151
    loads = _loads(n, dt_save)
    ref = itg.integrate(exact_term, itg.CacciolaMuscolino(), loads=loads, dt_save=dt_save).q
    errs = []
    for sub in (1, 2, 4):
        q = itg.integrate(term, itg.ETDRK4(), loads=loads, dt_save=dt_save, substeps=sub).q
        errs.append(float(jnp.abs(q - ref).max() / jnp.abs(ref).max()))
    assert errs[0] < 1e-3
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.5), (errs, orders)


def _hysteretic_term(k):
    """A Bouc-Wen-like joint on mode 1: f = -k z, z' = v1 - 40 |v1| z (internal state, force of q')."""

    def rhs(t, q, v, z, p, a):
        f = jnp.zeros_like(q).at[0].add(-k * z[0])
        return p + f, (v[0] - 40.0 * jnp.abs(v[0]) * z[0])[None]

    return itg.StateTerm(OMEGA, ZETA, rhs, internal=1)


def test_restarts_equal_separate_runs():
    """Two records in one scan (restart at sample 120 from a given state) equal the two records run apart."""
    dt, n, k = 0.004, 300, 120
    loads = _loads(n, dt)
    term = _hysteretic_term(60.0)
    q_new, v_new = jnp.array([0.01, -0.002]), jnp.array([0.0, 0.05])
    restarts = jnp.zeros(n, bool).at[k].set(True)
    rq = jnp.zeros((n, 2)).at[k].set(q_new)
    rv = jnp.zeros((n, 2)).at[k].set(v_new)
    both = itg.integrate(term, itg.ETDRK4(), loads=loads, dt_save=dt, substeps=2, restarts=restarts,
                         restart_q=rq, restart_v=rv)
    first = itg.integrate(term, itg.ETDRK4(), loads=loads[:k], dt_save=dt, substeps=2)
    second = itg.integrate(term, itg.ETDRK4(), loads=loads[k:], dt_save=dt, substeps=2, q0=q_new, v0=v_new,
                           t0=k * dt)
    np.testing.assert_allclose(np.asarray(both.q[:k]), np.asarray(first.q), rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.asarray(both.q[k:]), np.asarray(second.q), rtol=0, atol=1e-13)
    np.testing.assert_allclose(np.asarray(both.z[k:]), np.asarray(second.z), rtol=0, atol=1e-13)
    assert float(jnp.abs(first.z).max()) > 1e-4  # the joint's state was away from its restart value


def test_restarts_of_the_implicit_scheme_restart_its_force_hand_over():
    """Cacciola-Muscolino carries the force at the step start; a restart recomputes it at the new start."""
    def force(t, q, a):
        return -2e4 * q**3

    term = itg.ModalTerm(OMEGA, ZETA, force)
    dt, n, k = 0.004, 200, 90
    loads = _loads(n, dt)
    q_new = jnp.array([0.02, 0.01])
    both = itg.integrate(term, loads=loads, dt_save=dt, restarts=jnp.zeros(n, bool).at[k].set(True),
                         restart_q=jnp.zeros((n, 2)).at[k].set(q_new))
    second = itg.integrate(term, loads=loads[k:], dt_save=dt, q0=q_new, t0=k * dt)
    np.testing.assert_allclose(np.asarray(both.q[k:]), np.asarray(second.q), rtol=0, atol=1e-12)


def test_batched_state_term_equals_cases_run_one_by_one():
    dt, n = 0.004, 150
    ks = jnp.array([20.0, 60.0, 150.0])
    loads = _loads(n, dt)
    batched = itg.integrate(_hysteretic_term(ks), itg.ETDRK4(), loads=loads[..., None] * jnp.ones(3), dt_save=dt)
    assert batched.z.shape == (n, 1, 3)
    for i in range(3):
        one = itg.integrate(_hysteretic_term(ks[i]), itg.ETDRK4(), loads=loads, dt_save=dt)
        np.testing.assert_allclose(np.asarray(batched.q[..., i]), np.asarray(one.q), rtol=1e-13, atol=1e-16)


def test_gradient_through_a_state_term_matches_finite_differences():
    dt, n = 0.004, 250
    loads = _loads(n, dt)

    def objective(k):
        sol = itg.integrate(_hysteretic_term(k), itg.ETDRK4(), loads=loads, dt_save=dt, substeps=2)
        return jnp.sum(sol.q[:, 0] ** 2) + jnp.sum(sol.z**2)

    k, h = 60.0, 1e-3
    g = jax.grad(objective)(k)
    fd = (objective(k + h) - objective(k - h)) / (2 * h)
    assert float(g) == pytest.approx(float(fd), rel=1e-6)
    assert float(jax.jacfwd(objective)(k)) == pytest.approx(float(g), rel=1e-10)


def test_state_term_errors_name_the_fix():
    term = _hysteretic_term(60.0)
    loads = _loads(10, 0.01)
    with pytest.raises(ValueError, match="z0 must have shape"):
        itg.integrate(term, itg.ETDRK4(), loads=loads, dt_save=0.01, z0=jnp.zeros(3))
    with pytest.raises(ValueError, match="restarts must be a bool array"):
        itg.integrate(term, itg.ETDRK4(), loads=loads, dt_save=0.01, restarts=jnp.zeros(4, bool))
    with pytest.raises(ValueError, match="CheckpointAdjoint"):
        itg.integrate(itg.ModalTerm(OMEGA, ZETA, lambda t, q, a: -q**3), loads=loads, dt_save=0.01,
                      restarts=jnp.zeros(10, bool), adjoint=itg.DiscreteAdjoint())
    with pytest.raises(ValueError, match="z0"):
        itg.integrate(itg.LinearModalTerm(OMEGA, ZETA), loads=loads, dt_save=0.01, z0=jnp.zeros(1))
