"""The hand-written reverse pass (DiscreteAdjoint) against finite differences and against autodiff."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import integrators as itg
import rom

OMEGA = jnp.array([3.0, 7.0, 11.0])
ZETA = jnp.array([0.02, 0.05, 0.01])


def _rel(a, b):
    return float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b)))


def _gear_like(n_modes=8, n_nl=3, batch=3):
    """A stiff-ish ROM: n_modes modes up to ~1.3 kHz, polynomial on the first n_nl, per-case cubic factors."""
    rng = np.random.default_rng(5)
    omega = 2 * np.pi * np.geomspace(34.0, 1303.0, n_modes)
    phi = np.array([[1.1 * (-0.9) ** r for r in range(n_modes)]])
    c = rng.standard_normal(rom.n_cubic(n_nl)) * 2e4
    d = np.abs(rng.standard_normal(rom.n_quartic(n_nl))) * 2e6
    base = rom.ModalROM.from_potential(omega[:n_nl], np.full(n_nl, 0.02), phi[:, :n_nl], ["wheel:z"], c, d)
    model = rom.ModalROM(omega, np.full(n_modes, 0.02), phi, ["wheel:z"], base.quadratic, base.cubic)
    amps = jnp.linspace(0.8, 1.2, batch)
    factors = jnp.linspace(1.2, 0.8, batch)
    return model, amps, factors


def _gear_loss(model, amps, factors, adjoint, rtol=1e-12):
    per_case = eqx.tree_at(lambda m: m.cubic, model, model.cubic[..., None] * factors)
    phi = per_case.phi[0]

    def load(t, args):  # a 20 ms half-sine impact pulse at the wheel (closes over phi: a model parameter)
        pulse = jnp.where(t < 0.02, jnp.sin(jnp.pi * jnp.clip(t, 0.0, 0.02) / 0.02), 0.0) * 3e3
        return phi[:, None] * (pulse * amps)[None, :]

    sol = itg.integrate(rom.ROMTerm(per_case), itg.CacciolaMuscolino(rtol=rtol), load_fn=load, n_save=40,
                        dt_save=1e-3, substeps=3, adjoint=adjoint)
    y = jnp.einsum("tlb,l->tb", sol.q, phi)
    return jnp.sum(y**2) * 1e6


@pytest.fixture(scope="module")
def gear_gradient():
    """The gear-like ROM's loss and its DiscreteAdjoint gradient (one compile of the reverse pass, used twice)."""
    model, amps, factors = _gear_like()
    return model, amps, factors, jax.jit(jax.grad(lambda m: _gear_loss(m, amps, factors, itg.DiscreteAdjoint())))(model)


def test_discrete_adjoint_matches_central_differences_for_every_rom_coefficient(gear_gradient):
    model, amps, factors, grad = gear_gradient
    loss = jax.jit(lambda m: _gear_loss(m, amps, factors, None))
    for name in ("omega", "zeta", "phi", "quadratic", "cubic"):
        base = getattr(model, name)
        direction = jnp.asarray(np.random.default_rng(len(name)).standard_normal(base.shape)) * base
        h = 1e-6
        fd = (loss(eqx.tree_at(lambda m: getattr(m, name), model, base + h * direction))
              - loss(eqx.tree_at(lambda m: getattr(m, name), model, base - h * direction))) / (2 * h)
        ours = jnp.sum(getattr(grad, name) * direction)
        assert abs(float(ours / fd) - 1) < 1e-6, (name, float(ours), float(fd))


def test_discrete_and_checkpoint_adjoints_agree_and_share_the_forward_run():
    model, amps, factors = _gear_like()
    out = {}
    for label, adjoint in (("discrete", itg.DiscreteAdjoint()), ("checkpoint", itg.CheckpointAdjoint())):
        value, grad = jax.jit(jax.value_and_grad(lambda m: _gear_loss(m, amps, factors, adjoint, 1e-8)))(model)
        out[label] = (value, grad)
    assert float(out["discrete"][0]) == float(out["checkpoint"][0])
    for name in ("omega", "zeta", "phi", "quadratic", "cubic"):
        # both take each step's Jacobian at its solution (measured <= 6e-12; 3e-5 to 6e-5 when the autodiff
        # pass held the predictor's)
        assert _rel(getattr(out["discrete"][1], name), getattr(out["checkpoint"][1], name)) < 1e-9, name


def _closure_loss(k, loads, q0, v0, adjoint):
    # the force closes over a traced coefficient; cases by vmap over single-case runs
    term = itg.ModalTerm(OMEGA, ZETA, lambda t, q, a: -k * q**3 - 0.3 * k * q[::-1] ** 2)

    def one(ld, a, b):
        sol = itg.integrate(term, loads=ld, dt_save=0.05, substeps=4, q0=a, v0=b, adjoint=adjoint)
        return jnp.sum(sol.q**2) + jnp.sum(jnp.sin(sol.v))

    return jnp.sum(jax.vmap(one, in_axes=(2, 1, 1))(loads, q0, v0))


_CLOSURE_GRAD = eqx.filter_jit(jax.grad(_closure_loss, argnums=(0, 1, 2, 3)))


@pytest.fixture(scope="module")
def closure_gradient():
    """Inputs of _closure_loss and their DiscreteAdjoint gradients (one compile, used twice)."""
    tt = jnp.linspace(0.0, 2.0, 41)
    loads = jnp.stack([jnp.sin(2 * tt), jnp.cos(3 * tt), 0.5 * tt], 1)[:, :, None] * jnp.array([1.0, 2.0])
    inputs = (jnp.asarray(2.0), loads, jnp.full((3, 2), 0.1), jnp.zeros((3, 2)))
    return inputs, _CLOSURE_GRAD(*inputs, itg.DiscreteAdjoint())


def test_gradients_wrt_closed_over_force_coefficient_loads_and_initial_state(closure_gradient):
    inputs, ours = closure_gradient
    grad = _CLOSURE_GRAD
    # the autodiff pass through vmapped Newton solves: this used to fail (tangents of the closed-over k
    # reached the Newton while-loop, which reverse mode rejects); the force is now closure-converted
    ref = grad(*inputs, itg.CheckpointAdjoint())
    for a, b in zip(ours, ref):
        assert _rel(a, b) < 1e-7
    h = 1e-6
    loss = eqx.filter_jit(_closure_loss)
    fd = (loss(2.0 + h, *inputs[1:], None) - loss(2.0 - h, *inputs[1:], None)) / (2 * h)
    assert abs(float(ours[0] / fd) - 1) < 1e-6


def test_linear_term_gradients_are_exact_to_rounding():
    tt = jnp.linspace(0.0, 2.0, 41)
    loads = jnp.stack([jnp.sin(2 * tt), jnp.cos(3 * tt), 0.5 * tt], 1)

    def loss(om, ze, ld, adjoint):
        sol = itg.integrate(itg.LinearModalTerm(om, ze), loads=ld, dt_save=0.05, substeps=3, adjoint=adjoint)
        return jnp.sum(sol.q**2) + jnp.sum(sol.v * tt[:, None])

    grad = eqx.filter_jit(jax.grad(loss, argnums=(0, 1, 2)))
    ours = grad(OMEGA, ZETA, loads, itg.DiscreteAdjoint())
    ref = grad(OMEGA, ZETA, loads, None)
    for a, b in zip(ours, ref):
        assert _rel(a, b) < 1e-12


def test_gradients_wrt_sample_interval_start_time_and_args():
    def loss(dt_save, t0, amp, adjoint):
        term = itg.ModalTerm(OMEGA, ZETA, lambda t, q, a: -a * q**3 * (1 + 0.1 * jnp.sin(t)))
        sol = itg.integrate(term, load_fn=lambda t, a: jnp.array([jnp.sin(3 * t), jnp.cos(t), t]) * a, args=amp,
                            n_save=30, dt_save=dt_save, t0=t0, substeps=3, adjoint=adjoint)
        return jnp.sum(sol.q**2)

    inputs = tuple(jnp.asarray(x) for x in (0.05, 0.3, 1.5))
    grad = eqx.filter_jit(jax.grad(loss, argnums=(0, 1, 2)))
    ours = grad(*inputs, itg.DiscreteAdjoint())
    ref = grad(*inputs, None)
    for a, b in zip(ours, ref):
        assert abs(float(a / b) - 1) < 1e-7
    h = 1e-7
    value = eqx.filter_jit(loss)
    fd = (value(inputs[0] + h, *inputs[1:], None) - value(inputs[0] - h, *inputs[1:], None)) / (2 * h)
    assert abs(float(ours[0] / fd) - 1) < 1e-5


def test_discrete_adjoint_rejects_stored_substeps_of_explicit_solvers_forward_mode_and_bad_adjoints():
    term = itg.ModalTerm(OMEGA, ZETA, lambda t, q, a: -q**3)
    loads = jnp.ones((5, 3))
    # traced, not run (jax.eval_shape): the check is made while tracing, without compiling ETDRK4's set-up
    with pytest.raises(ValueError, match="store_substeps"):
        jax.eval_shape(lambda: itg.integrate(term, itg.ETDRK4(), loads=loads, dt_save=0.1,
                                             adjoint=itg.DiscreteAdjoint(store_substeps=True)))
    # the library's own check, or (the tests check annotations at run time) the annotation's: both name the argument
    with pytest.raises(TypeError, match="adjoint must be|parameter 'adjoint'"):
        itg.integrate(term, loads=loads, dt_save=0.1, adjoint="discrete")

    def q_end(scale):
        return itg.integrate(term, loads=loads * scale, dt_save=0.1, adjoint=itg.DiscreteAdjoint()).q[-1]

    with pytest.raises(TypeError, match="forward-mode"):
        jax.jvp(q_end, (1.0,), (1.0,))


@pytest.mark.parametrize("n_nl", [3, 8])
def test_rom_force_at_points_equals_one_call_per_point(n_nl):
    # ROMTerm evaluates k points in one call (the adjoint's one product per interval); it must equal the
    # base class's one call per point, for shared and per-case coefficients, on all or some modes.
    model, _, factors = _gear_like(n_modes=8, n_nl=n_nl)
    per_case = eqx.tree_at(lambda m: m.cubic, model, model.cubic[..., None] * factors)
    qs = jnp.asarray(np.random.default_rng(3).standard_normal((4, 8, factors.size))) * 1e-3
    ts = jnp.linspace(0.0, 0.01, 4)
    for m in (model, per_case):
        term = rom.ROMTerm(m)
        ref = itg.AbstractModalTerm.force_at_points(term, ts, qs, None)
        assert _rel(term.force_at_points(ts, qs, None), ref) < 1e-13
        q_nl = qs[:, :n_nl]
        ref = itg.AbstractModalTerm.nonlinear_force_at_points(term, ts, q_nl, None)
        assert _rel(term.nonlinear_force_at_points(ts, q_nl, None), ref) < 1e-13


def test_stored_substeps_give_the_re_solved_gradients(gear_gradient, closure_gradient):
    # store_substeps replays each step from its stored implicit solution instead of re-solving Newton: the
    # same discrete derivative, up to the Newton tolerance (the replay evaluates the end-point force exactly)
    model, amps, factors, resolved = gear_gradient
    stored = jax.jit(jax.grad(lambda m: _gear_loss(m, amps, factors, itg.DiscreteAdjoint(store_substeps=True))))(model)
    for name in ("omega", "zeta", "phi", "quadratic", "cubic"):
        assert _rel(getattr(stored, name), getattr(resolved, name)) < 1e-9, name
    # all modes implicit, cases by vmap, derivatives w.r.t. a closed-over coefficient, loads and initial state
    inputs, resolved = closure_gradient
    for a, b in zip(_CLOSURE_GRAD(*inputs, itg.DiscreteAdjoint(store_substeps=True)), resolved):
        assert _rel(a, b) < 1e-9


def _stiff_cubic_losses(params, amps, adjoint, solver):
    """Per case: a stiff cubic spring (k q^3 >> omega^2 q at the response) stepped at dt = 0.05 s."""
    k, omega1, q0 = params  # k, q0: per case (2,); omega1 shared
    tt = jnp.linspace(0.0, 2.0, 41)
    loads = jnp.stack([jnp.sin(2 * tt), jnp.cos(3 * tt), 0.5 * tt], 1)

    def one(kk, q00, amp):  # the force closes over the traced k
        term = itg.ModalTerm(OMEGA.at[0].set(omega1), ZETA, lambda t, q, a: -kk * q**3 - 0.3 * kk * q[::-1] ** 2)
        sol = itg.integrate(term, solver, loads=loads * amp, dt_save=0.05, q0=jnp.zeros(3).at[0].set(q00),
                            adjoint=adjoint)
        return jnp.sum(sol.q**2) + jnp.sum(jnp.sin(sol.v)), sol.newton_iterations

    return jax.vmap(one)(k, q0, amps)


def test_checkpoint_gradient_takes_the_jacobian_at_the_solution_where_the_predictor_is_poor():
    """At the default Newton tolerance, CheckpointAdjoint's gradient is the implicit-function theorem's.

    The predictor (the force frozen at the step start) is far off here: one case converges on the fast
    path at every step, the other (a 10x larger load) needs full Newton at most steps.  Differentiating
    the last update with the Newton matrix it was made with (the predictor's, or the last iterate's)
    gave gradients off by 5e-5 to 5e-3 (measured); with the Jacobian at the solution they match finite
    differences of a tight-tolerance run and DiscreteAdjoint to ~1e-9.
    """
    amps = jnp.array([3.0, 30.0])
    params = (jnp.array([50.0, 50.0]), jnp.asarray(3.0), jnp.array([0.3, 0.3]))

    def total(p, adjoint):
        return jnp.sum(_stiff_cubic_losses(p, amps, adjoint, itg.CacciolaMuscolino())[0])

    # forward mode (jax.jvp through the custom JVP of the last update), which also gives the run's Newton counts
    direction = (jnp.array([1.0, -2.0]), jnp.asarray(0.5), jnp.array([0.3, 1.0]))
    (_, its), (jvp, _) = jax.jit(lambda p, d: jax.jvp(
        lambda pp: _stiff_cubic_losses(pp, amps, None, itg.CacciolaMuscolino()), (p,), (d,)))(params, direction)
    assert bool(jnp.all(its[0, 1:] == 1)) and int(jnp.sum(its[1, 1:] >= 2)) > 20  # both Newton paths taken
    ck = jax.jit(jax.grad(lambda p: total(p, itg.CheckpointAdjoint())))(params)
    da = jax.jit(jax.grad(lambda p: total(p, itg.DiscreteAdjoint())))(params)
    tight = jax.jit(lambda p: _stiff_cubic_losses(p, amps, None, itg.CacciolaMuscolino(rtol=1e-14))[0])
    for i, h in enumerate((5e-3, 3e-5, 1e-5)):  # relative steps 1e-4 and 1e-5: truncation and rounding ~1e-10
        up = tuple(x + h if j == i else x for j, x in enumerate(params))
        down = tuple(x - h if j == i else x for j, x in enumerate(params))
        fd = (tight(up) - tight(down)) / (2 * h)  # per case: the cases are independent
        fd = jnp.sum(fd) if i == 1 else fd
        assert _rel(ck[i], fd) < 1e-7, (i, ck[i], fd)
        assert _rel(ck[i], da[i]) < 1e-7, (i, ck[i], da[i])
    assert abs(float(jnp.sum(jvp)) / float(sum(jnp.sum(g * d) for g, d in zip(ck, direction))) - 1) < 1e-10
