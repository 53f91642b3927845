"""State terms stepped by the implicit Cacciola-Muscolino scheme (the coupled step, z as rates of auxiliary coordinates).

References: the matrix exponential of the whole linear system (modes, an extra damping and a lag state
fed back to a mode) under piecewise-linear loads; ETDRK4 on the same Bouc-Wen joint (a consistency check
between two of our solvers); CheckpointAdjoint against DiscreteAdjoint and central finite differences.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import integrators as itg
from identification._augmented import NamedLawTerm

OMEGA = jnp.array([2 * np.pi * 2.0, 2 * np.pi * 9.0])
ZETA = jnp.array([0.02, 0.05])
C_EXTRA = np.array([1.5, 4.0])  # extra viscous damping -c q'
K_LAG, TAU = 300.0, 0.05  # a lag state z' = (q_1 - z) / tau fed back to mode 1 as -k z


def _loads(n, dt):
    t = np.arange(n) * dt
    return jnp.asarray(np.stack([np.sin(2 * np.pi * 1.3 * t), 0.5 * np.cos(2 * np.pi * 4.1 * t)], 1) * 40.0)


def _per_mode(x, like):
    """A per-mode vector shaped to broadcast against (l, *cases)."""
    return jnp.reshape(x, x.shape + (1,) * (like.ndim - 1))


def _lag_term(k=K_LAG, omega=OMEGA):
    c = jnp.asarray(C_EXTRA)

    def rhs(t, q, v, z, p, args):
        return p - _per_mode(c, v) * v - jnp.zeros_like(q).at[0].set(k * z[0]), ((q[0] - z[0]) / TAU)[None]

    return itg.StateTerm(omega, ZETA, rhs, internal=1)


def _lag_exact(loads, dt_save, x0):
    """x = (q, q', z) at the samples: per interval, expm of the system with the load (value, slope) as states."""
    w, zt = np.asarray(OMEGA), np.asarray(ZETA)
    a = np.zeros((5, 5))
    a[0:2, 2:4] = np.eye(2)
    a[2:4, 0:2] = -np.diag(w**2)
    a[2:4, 2:4] = -np.diag(2 * zt * w + C_EXTRA)
    a[2, 4] = -K_LAG
    a[4, 0], a[4, 4] = 1 / TAU, -1 / TAU
    big = np.zeros((9, 9))  # (x, p, p'): p' constant over the interval
    big[:5, :5] = a
    big[2:4, 5:7] = np.eye(2)
    big[5:7, 7:9] = np.eye(2)
    flow = scipy.linalg.expm(big * dt_save)
    loads = np.asarray(loads)
    xs = [np.asarray(x0)]
    for k in range(loads.shape[0] - 1):
        y = np.concatenate([xs[-1], loads[k], (loads[k + 1] - loads[k]) / dt_save])
        xs.append((flow @ y)[:5])
    return np.array(xs)


def test_linear_lag_state_converges_at_second_order_to_the_matrix_exponential():
    """Steps h, h/2, h/4 (one compile: dt_save traced, n fixed), each against the exact flow of its own samples."""
    n, t_window = 161, 0.8
    q0, v0, z0 = jnp.array([0.01, -0.004]), jnp.array([0.0, 0.1]), jnp.array([0.003])
    run = jax.jit(lambda loads, dt: itg.integrate(_lag_term(), itg.CacciolaMuscolino(), loads=loads, dt_save=dt,
                                                  q0=q0, v0=v0, z0=z0))
    errors = []
    for dt in (0.02, 0.01, 0.005):
        loads = _loads(n, dt)
        sol = run(loads, dt)
        assert sol.result == itg.RESULTS.successful and bool(jnp.all(sol.converged))
        assert sol.z.shape == (n, 1) and sol.q.shape == (n, 2) and sol.newton_iterations.shape == (n,)
        assert int(sol.newton_iterations.max()) >= 1  # the implicit step did solve
        k = int(round(t_window / dt)) + 1
        exact = _lag_exact(loads[:k], dt, np.concatenate([q0, v0, z0]))
        got = np.concatenate([sol.q, sol.v, sol.z], axis=1)[:k]
        errors.append(np.abs(got - exact).max() / np.abs(exact).max())
    errors = np.array(errors)
    orders = np.log2(errors[:-1] / errors[1:])
    assert errors[-1] < 1e-2
    assert np.all((orders > 1.9) & (orders < 2.2)), (errors, orders)


def test_linear_lag_state_with_load_fn_and_substeps_matches_the_sampled_loads():
    """A load function that is the samples' interpolant gives the same run as the samples."""
    dt_save, n = 0.02, 41
    loads = _loads(n, dt_save)
    ts = np.arange(n) * dt_save

    def load_fn(t, args):
        return jnp.stack([jnp.interp(t, ts, loads[:, i]) for i in range(2)])

    term = _lag_term()
    a = itg.integrate(term, loads=loads, dt_save=dt_save, substeps=3, z0=jnp.array([0.01]))
    b = itg.integrate(term, load_fn=load_fn, n_save=n, dt_save=dt_save, substeps=3, z0=jnp.array([0.01]))
    np.testing.assert_allclose(np.asarray(b.q), np.asarray(a.q), rtol=0, atol=1e-12 * float(jnp.abs(a.q).max()))
    np.testing.assert_allclose(np.asarray(b.z), np.asarray(a.z), rtol=0, atol=1e-12 * float(jnp.abs(a.z).max()))


def _bouc_wen_term(dt):
    """The ROM's Bouc-Wen law (``rom.get_law('bouc_wen')``) at a DOF with shape row (1, 0.6): k, alpha, beta, gamma."""
    values = (jnp.array([900.0, 0.3, 60.0, 20.0]),)
    rows = jnp.array([[1.0, 0.6]])
    return NamedLawTerm(OMEGA, ZETA, lambda q: jnp.zeros_like(q), values, rows, jnp.asarray(dt), None, ("bouc_wen",),
                        (0.0,))


def _sine_loads(t, args):
    return jnp.stack([jnp.sin(2 * np.pi * 1.3 * t), 0.5 * jnp.cos(2 * np.pi * 4.1 * t)]) * 40.0


def test_bouc_wen_joint_agrees_with_etdrk4_and_its_error_shrinks_with_dt():
    """The same smooth load (load_fn) through both solvers; CM at h = 10, 5, 2.5, 1.25 ms (one compile)."""
    t_window, n = 1.2, 961
    ref_dt = 0.000625
    ref = itg.integrate(_bouc_wen_term(ref_dt), itg.ETDRK4(), load_fn=_sine_loads, n_save=int(t_window / ref_dt) + 1,
                        dt_save=ref_dt)
    assert float(jnp.abs(ref.z).max()) > 1e-3  # the joint's state moves well into its hysteretic range
    run = jax.jit(lambda dt: itg.integrate(_bouc_wen_term(dt), itg.CacciolaMuscolino(), load_fn=_sine_loads, n_save=n,
                                           dt_save=dt))
    scale = float(jnp.abs(ref.q).max())
    errors = []
    for dt in (0.01, 0.005, 0.0025, 0.00125):
        sol = run(dt)
        assert sol.result == itg.RESULTS.successful
        every = int(round(dt / ref_dt))
        k = ref.q.shape[0] // every + 1
        errors.append(float(jnp.abs(sol.q[:k] - ref.q[::every]).max()) / scale)
    errors = np.array(errors)
    # shrinks as dt^2 (measured orders 1.9-2.2 although |v| makes the law not quite smooth)
    assert np.all(errors[1:] < 0.3 * errors[:-1]), errors
    assert errors[-1] < 1e-4, errors  # at dt = 1.25 ms the two solvers agree to 1e-4 of the response (4.3e-5)


def _smooth_state_term(k, omega):
    """A lag state with a cubic spring on mode 1: smooth, so finite differences are clean."""
    c = jnp.asarray(C_EXTRA)

    def rhs(t, q, v, z, p, args):
        f = jnp.zeros_like(q).at[0].set(k * z[0] + 4e4 * q[0] ** 3)
        return p - c * v - f, ((q[0] - z[0]) / TAU)[None]

    return itg.StateTerm(omega, ZETA, rhs, internal=1)


# The adjoints at the default Newton tolerance: CheckpointAdjoint differentiates the step's last update with the
# Jacobian at the solution (as DiscreteAdjoint does), so the two agree to ~the tolerance.  (It used to take the
# Jacobian at the predictor: 1e-7 apart here, 3e-4 for d/dz0 in one case measured, and this test ran Newton to
# rtol=1e-14.)  Finite differences of a tight-tolerance forward run: at the default tolerance the value jumps
# by ~rtol where a step's Newton count changes.
SOLVER_TIGHT = itg.CacciolaMuscolino(rtol=1e-14)


@pytest.fixture(scope="module")
def gradients():
    dt_save, n = 0.01, 81
    loads = _loads(n, dt_save)

    def loss(params, adjoint, solver=itg.CacciolaMuscolino()):
        k, omega0, z0 = params
        term = _smooth_state_term(k, OMEGA.at[0].set(omega0))  # k closed over by the term's function
        sol = itg.integrate(term, solver, loads=loads, dt_save=dt_save, substeps=2, z0=z0[None], adjoint=adjoint)
        return jnp.sum(sol.q[:, 0] ** 2) + 0.5 * jnp.sum(sol.v[:, 1] ** 2) + 10 * jnp.sum(sol.z**2)

    params = (jnp.asarray(K_LAG), OMEGA[0], jnp.asarray(0.02))
    ck = jax.jit(jax.grad(lambda p: loss(p, itg.CheckpointAdjoint())))(params)
    da = jax.jit(jax.grad(lambda p: loss(p, itg.DiscreteAdjoint())))(params)
    f = jax.jit(lambda p: loss(p, None, SOLVER_TIGHT))
    steps = (1e-3 * K_LAG, 1e-5 * float(OMEGA[0]), 1e-5)
    fd = []
    for i, h in enumerate(steps):
        up = tuple(x + h if j == i else x for j, x in enumerate(params))
        down = tuple(x - h if j == i else x for j, x in enumerate(params))
        fd.append((float(f(up)) - float(f(down))) / (2 * h))
    return [float(x) for x in ck], [float(x) for x in da], fd


@pytest.mark.parametrize("i, name", [(0, "force parameter k"), (1, "omega_1"), (2, "z0")])
def test_discrete_and_checkpoint_adjoints_agree_with_finite_differences(gradients, i, name):
    ck, da, fd = gradients
    assert abs(ck[i]) > 1e-6, name  # the loss does depend on it
    assert da[i] == pytest.approx(ck[i], rel=1e-10), name  # (measured <= 2e-13; 9e-8 with the predictor's J)
    assert ck[i] == pytest.approx(fd[i], rel=1e-5), name


def test_impossible_step_is_flagged_not_nan():
    """z' = K e^z with K dt = 2: the trapezoidal step's y = K exp(dt/2 (K + y)) has no solution (K dt/2 e^(K dt/2 + 1) > 1)."""
    dt = 0.01
    kk = 2.0 / dt
    term = itg.StateTerm(OMEGA, ZETA, lambda t, q, v, z, p, a: (p, kk * jnp.exp(z)), internal=1)
    sol = itg.integrate(term, loads=jnp.zeros((5, 2)), dt_save=dt, throw=False)
    assert sol.result != itg.RESULTS.successful
    assert int(sol.first_failure) == 1 and not bool(sol.converged[1])
    assert int(sol.newton_iterations[1]) == itg.CacciolaMuscolino().max_iterations


def test_batched_state_term_equals_cases_one_by_one():
    dt_save, n = 0.01, 61
    ks = jnp.array([100.0, 300.0, 900.0])
    loads = _loads(n, dt_save)
    batched = itg.integrate(_lag_term(ks), loads=loads[..., None] * jnp.ones(3), dt_save=dt_save, substeps=2)
    assert batched.z.shape == (n, 1, 3) and batched.newton_iterations.shape == (n, 3)
    one = itg.integrate(_lag_term(ks[2]), loads=loads, dt_save=dt_save, substeps=2)
    np.testing.assert_allclose(np.asarray(batched.q[..., 2]), np.asarray(one.q), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.asarray(batched.z[..., 2]), np.asarray(one.z), rtol=1e-12, atol=1e-15)
    assert float(jnp.abs(batched.q[..., 0] - batched.q[..., 2]).max()) > 1e-4  # the cases differ


def test_restarts_under_the_implicit_scheme_name_the_fix():
    with pytest.raises(ValueError, match="restarts=.*ETDRK4"):
        itg.integrate(_lag_term(), loads=_loads(10, 0.01), dt_save=0.01, restarts=jnp.zeros(10, bool))


def test_discrete_adjoint_of_a_python_float_closed_over_or_in_args():
    """jax.grad at a Python float: a custom VJP hands it back as a Python scalar; it must stay an input (was 0)."""
    dt, n = 0.01, 30
    loads = _loads(n, dt)

    def loss(k, in_args):
        def rhs(t, q, v, z, p, a):
            kk = a if in_args else k
            return p - jnp.zeros_like(q).at[0].set(kk * z[0]), ((q[0] - z[0]) / TAU)[None]

        term = itg.StateTerm(OMEGA, ZETA, rhs, internal=1)
        sol = itg.integrate(term, loads=loads, dt_save=dt, substeps=2, args=k if in_args else None,
                            adjoint=itg.DiscreteAdjoint())
        return jnp.sum(sol.q**2)

    closed = float(jax.grad(lambda k: loss(k, False))(300.0))
    in_args = float(jax.grad(lambda k: loss(k, True))(300.0))
    value = jax.jit(lambda k: loss(k, True))
    fd = (float(value(300.3)) - float(value(299.7))) / 0.6
    assert closed == pytest.approx(fd, rel=1e-5) and abs(fd) > 1e-4
    assert in_args == pytest.approx(closed, rel=1e-12)


def test_hysteretic_joint_adjoints_agree_at_the_default_tolerance():
    """The Bouc-Wen joint at h = 2.5 ms: most steps converge on the coupled step's fast path.

    Its last update used to be differentiated with the Jacobian at the extrapolated predictor: the
    CheckpointAdjoint gradient was then 2e-6 off DiscreteAdjoint's for the load amplitude (measured; 3e-6 for
    z0 over 120 steps); with the Jacobian at the solution they agree to rounding, and match central
    differences of a tight-tolerance forward run to ~1e-9.
    """
    dt = 0.0025

    def loss(p, adjoint, solver=itg.CacciolaMuscolino()):
        amp, z0 = p
        sol = itg.integrate(_bouc_wen_term(dt), solver, load_fn=lambda t, a: _sine_loads(t, a) * amp, n_save=61,
                            dt_save=dt, z0=z0[None], adjoint=adjoint)
        return jnp.sum(sol.q**2) + jnp.sum(sol.z**2), sol.newton_iterations

    params = (jnp.asarray(1.0), jnp.asarray(0.001))
    its = loss(params, None)[1]
    assert int(jnp.sum(its[1:] == 2)) > 50  # the fast path (its two updates) on most of the 60 steps
    ck = jax.jit(jax.grad(lambda p: loss(p, itg.CheckpointAdjoint())[0]))(params)
    da = jax.jit(jax.grad(lambda p: loss(p, itg.DiscreteAdjoint())[0]))(params)
    tight = jax.jit(lambda p: loss(p, None, SOLVER_TIGHT)[0])
    for i, h in enumerate((1e-5, 1e-8)):
        up = tuple(x + h if j == i else x for j, x in enumerate(params))
        down = tuple(x - h if j == i else x for j, x in enumerate(params))
        fd = (float(tight(up)) - float(tight(down))) / (2 * h)
        assert float(ck[i]) == pytest.approx(float(da[i]), rel=1e-10), i
        assert float(ck[i]) == pytest.approx(fd, rel=1e-6), i
