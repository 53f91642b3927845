"""Nonlinear stepping: convergence order against diffrax, energy, batching, gradients, failures."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import integrators as itg
import rom

L = 4
W = 2 * np.pi * np.array([34.09, 78.52, 84.00, 137.81])


def _strong_rom(zeta=0.02):
    rng = np.random.default_rng(7)
    phi = rng.standard_normal((3, L)) * 0.5
    a = rng.standard_normal((L, rom.n_quadratic(L))) * 2e5
    b = np.abs(rng.standard_normal((L, rom.n_cubic(L)))) * 4e8
    return rom.ModalROM(W, np.full(L, zeta), phi, ["wheel:z", "wheel:y", "s01:z"], a, b)


def _reference(model, q0, v0, p, t_end, n_save):
    def rhs(t, z, args):
        q, v = z[:L], z[L:]
        acc = p - 2 * model.zeta * model.omega * v - model.omega**2 * q - model.gamma(q)
        return jnp.concatenate([v, acc])

    ts = jnp.linspace(0, t_end, n_save)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rhs), diffrax.Dopri8(), 0.0, t_end, 1e-5, jnp.concatenate([q0, v0]),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-15), max_steps=200000,
    )
    return np.asarray(sol.ys[:, :L])


@pytest.mark.parametrize("solver,expected_order", [(itg.CacciolaMuscolino(), 2), (itg.ETDRK4(), 4)])
def test_converges_to_diffrax_with_observed_order(solver, expected_order):
    model = _strong_rom()
    q0 = jnp.array([4e-3, -1e-3, 2e-3, 1e-3])
    v0 = jnp.zeros(L)
    p = jnp.array([30.0, 0.0, -10.0, 5.0])
    n_save, dt_save = 21, 2.5e-3
    t_end = (n_save - 1) * dt_save
    ref = _reference(model, q0, v0, p, t_end, n_save)
    # the nonlinearity matters: the linear response is far off
    lin = rom.simulate(model.linear(), jnp.zeros((n_save, 3)), dt_save, q0=q0, v0=v0, substeps=8).q
    errs = []
    # the order asserted is the one between the two finest substep counts; each count is a compile (static), so
    # the coarser ones (whose orders were only printed) are not run
    subs = [16, 32] if expected_order == 2 else [8, 16]
    loads = jnp.broadcast_to(p, (n_save, L))
    for s in subs:
        sol = itg.integrate(rom.ROMTerm(model), solver, loads=loads, dt_save=dt_save, q0=q0, v0=v0, substeps=s)
        errs.append(np.max(np.abs(np.asarray(sol.q) - ref)) / np.max(np.abs(ref)))
    assert np.max(np.abs(np.asarray(lin) - ref)) / np.max(np.abs(ref)) > 100 * errs[-1]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert abs(orders[-1] - expected_order) < 0.35, (errs, orders)
    assert errs[-1] < (1e-4 if expected_order == 2 else 1e-7)


def test_energy_bounded_for_conservative_undamped_rom():
    rng = np.random.default_rng(3)
    c = rng.standard_normal(rom.n_cubic(L)) * 1e5
    d = np.abs(rng.standard_normal(rom.n_quartic(L))) * 2e8
    model = rom.ModalROM.from_potential(W, np.zeros(L), np.eye(L), [f"m{i}" for i in range(L)], c, d)
    assert rom.is_conservative(model.quadratic, model.cubic, L)
    q0 = jnp.array([3e-3, 1e-3, -2e-3, 1e-3])
    n = 10_001
    sol = rom.simulate(model, jnp.zeros((n, L)), 2e-4, q0=q0)
    q, v = sol.q, sol.v
    energy = 0.5 * jnp.sum(v**2 + model.omega**2 * q**2, axis=1) + jax.vmap(
        lambda x: rom.polynomial_potential(x, c, d)
    )(q)
    e = np.asarray(energy)
    rel = np.abs(e - e[0]) / e[0]
    assert rel.max() < 2e-3
    # no drift: the error oscillates, it does not accumulate
    assert abs(e[-2000:].mean() - e[:2000].mean()) / e[0] < 2e-4


def test_vmap_equals_python_loop():
    model = _strong_rom()
    rng = np.random.default_rng(0)
    forces = jnp.asarray(rng.standard_normal((5, 200, 3)) * 50)

    def run(f, scale):
        m = eqx_scale_cubic(model, scale)
        return rom.simulate(m, f, 1e-4, substeps=2).y

    scales = jnp.linspace(0.5, 1.5, 5)
    batched = jax.jit(jax.vmap(run))(forces, scales)
    single = jax.jit(run)  # one compilation for the whole loop
    for i in range(5):
        np.testing.assert_allclose(
            np.asarray(batched[i]), np.asarray(single(forces[i], scales[i])), rtol=1e-12, atol=1e-18
        )
    many = rom.simulate_many(model, forces, 1e-4, substeps=2)
    np.testing.assert_allclose(np.asarray(many.t), np.arange(200) * 1e-4, rtol=0, atol=1e-15)
    sharded = many.y
    # one run per case with the model as it is: the loop above's compiled `single` with the cubic scaled by
    # exactly 1 (x * 1.0 == x in floating point), instead of compiling the unscaled run again
    looped = np.stack([np.asarray(single(forces[i], jnp.ones_like(scales[i]))) for i in range(5)])
    np.testing.assert_allclose(np.asarray(sharded), looped, rtol=1e-12, atol=1e-18)


def eqx_scale_cubic(model, s):
    import equinox as eqx

    return eqx.tree_at(lambda m: m.cubic, model, model.cubic * s)


def test_grad_through_5000_steps_matches_finite_differences():
    model = _strong_rom()
    n = 5000
    t = np.arange(n) * 1e-4
    pulse = np.where(t < 0.02, np.sin(np.pi * t / 0.02), 0.0) * 400.0
    forces = jnp.zeros((n, 3)).at[:, 0].set(pulse)

    def loss(params):
        omega, zeta, a, b, amp = params
        m = rom.ModalROM(omega, zeta, model.phi, model.dofs, a, b)
        y = rom.simulate(m, forces * amp, 1e-4).y
        return jnp.sum(y[:, 0] ** 2) * 1e4

    params = (model.omega, model.zeta, model.quadratic, model.cubic, jnp.asarray(1.0))
    grads = jax.jit(jax.grad(loss))(params)
    rng = np.random.default_rng(1)
    f_loss = jax.jit(loss)
    base = float(f_loss(params))
    for leaf_i, (g, x) in enumerate(zip(grads, params)):
        x = np.asarray(x)
        g = np.asarray(g)
        # the most influential entry (relative sensitivity |g x|) and a random one
        picks = [np.unravel_index(np.argmax(np.abs(g * x)), x.shape) if x.ndim else ()]
        if x.ndim:
            picks.append(tuple(rng.integers(0, s) for s in x.shape))
        for idx in picks:
            h = 1e-5 * max(abs(x[idx]), 1e-3)
            xp, xm = x.copy(), x.copy()
            xp[idx] += h
            xm[idx] -= h
            pp = list(params)
            pp[leaf_i] = jnp.asarray(xp)
            pm = list(params)
            pm[leaf_i] = jnp.asarray(xm)
            fd = float(f_loss(tuple(pp)) - f_loss(tuple(pm))) / (2 * h)
            roundoff = 1e-15 * abs(base) / h
            assert abs(g[idx] - fd) <= 1e-5 * abs(fd) + 10 * roundoff, (leaf_i, idx, g[idx], fd)


def test_newton_failure_is_reported_not_nan():
    model = _strong_rom()
    forces = jnp.zeros((50, 3)).at[:, 0].set(4e4)  # far beyond what 1 iteration can handle
    solver = itg.CacciolaMuscolino(max_iterations=1)
    sol = itg.integrate(rom.ROMTerm(model), solver, loads=model.modal_load(forces), dt_save=1e-3, throw=False)
    assert sol.result == itg.RESULTS.newton_not_converged
    assert int(sol.first_failure) == 1
    assert not bool(sol.converged[1])
    assert int(sol.newton_iterations[1]) == 1
    with pytest.raises(Exception, match="Newton"):
        itg.integrate(rom.ROMTerm(model), solver, loads=model.modal_load(forces), dt_save=1e-3, throw=True)
    good = itg.integrate(
        rom.ROMTerm(model), itg.CacciolaMuscolino(), loads=model.modal_load(forces) * 1e-3, dt_save=1e-3
    )
    assert good.result == itg.RESULTS.successful and int(good.first_failure) == -1


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(dt_save=0.0), "dt_save"),
        (dict(dt_save=-1e-3), "dt_save"),
        (dict(substeps=0), "substeps"),
        (dict(loads=np.full((10, 4), np.nan)), "loads"),
        (dict(loads=np.zeros((10, 3))), "loads"),
        (dict(q0=np.zeros(3)), "q0"),
    ],
)
def test_integrate_rejects_bad_input(kwargs, match):
    base = dict(loads=np.zeros((10, 4)), dt_save=1e-3)
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        itg.integrate(rom.ROMTerm(_strong_rom()), **base)


def test_reduced_newton_on_nonlinear_modes_equals_full_solve():
    """A force on the first modes only: the l-unknown and the reduced Newton agree."""
    model = _strong_rom()
    w_all = jnp.concatenate([model.omega, 2 * jnp.pi * jnp.array([433.49, 1303.38])])
    z_all = jnp.full(6, 0.02)

    def force(t, q, args):
        return jnp.concatenate([-model.gamma(q[:L]), jnp.zeros(2)])

    loads = jnp.zeros((100, 6)).at[:, 0].set(60.0).at[:, 5].set(1e3)
    full = itg.integrate(itg.ModalTerm(w_all, z_all, force), loads=loads, dt_save=2e-4)
    reduced = itg.integrate(itg.ModalTerm(w_all, z_all, force, acts_on=tuple(range(L))), loads=loads, dt_save=2e-4)
    np.testing.assert_allclose(np.asarray(reduced.q), np.asarray(full.q), rtol=1e-10, atol=1e-15)


def test_load_function_keeps_fourth_order_for_smooth_loads():
    model = _strong_rom()
    w = 2 * jnp.pi * 40.0

    def load(t, args):
        return jnp.array([200.0, 0.0, 0.0, 0.0]) * jnp.sin(w * t)

    def rhs(t, z, args):
        q, v = z[:L], z[L:]
        return jnp.concatenate(
            [v, load(t, None) - 2 * model.zeta * model.omega * v - model.omega**2 * q - model.gamma(q)]
        )

    n_save, dt_save = 11, 2e-3
    ts = jnp.linspace(0, (n_save - 1) * dt_save, n_save)
    ref = diffrax.diffeqsolve(
        diffrax.ODETerm(rhs), diffrax.Dopri8(), 0.0, ts[-1], 1e-5, jnp.zeros(2 * L), saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-16), max_steps=100000,
    ).ys[:, :L]
    errs = []
    for s in (4, 8, 16):
        sol = itg.integrate(rom.ROMTerm(model), itg.ETDRK4(), load_fn=load, n_save=n_save, dt_save=dt_save, substeps=s)
        errs.append(float(jnp.max(jnp.abs(sol.q - ref)) / jnp.max(jnp.abs(ref))))
    order = np.log2(errs[-2] / errs[-1])
    assert order > 3.5, errs
