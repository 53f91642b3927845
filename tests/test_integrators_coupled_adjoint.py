"""DiscreteAdjoint on integrate_coupled: the reverse pass over the stored block states against central finite
differences and against CheckpointAdjoint (autodiff through the scan).

Two runs: the plain drop rig (``rom.drop_term``, the gear ROM on its tire, a closed-form step Jacobian) with a
loss that reaches the term, the start state, ``observe`` and ``record`` through the values they close over; and
a two-mass oscillator under a time-dependent load passed in ``args`` (the start time, the load's amplitude and
frequency, a coordinate-dependent residual with the default forward-mode Jacobian).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import integrators as itg
import rom

SETTINGS = rom.DropSettings(duration=0.05, dt=1e-4, save_every=10)
ADJOINTS = {"checkpoint": itg.CheckpointAdjoint(), "discrete": itg.DiscreteAdjoint(),
            "stored": itg.DiscreteAdjoint(store_substeps=True)}


@pytest.fixture(scope="module")
def gear():
    return rom.synthetic_gear_rom()


def drop_loss(params, model, adjoint, solver=None):
    """Tire stiffness, mass and height -> a loss over the records, the observed work and the end state."""
    stiffness, mass, height = params
    rig = eqx.tree_at(lambda r: r.tire.vertical_stiffness, rom.DropRig.from_model(model), stiffness)
    term = rom.drop_term(rig, rom.DropCase(mass, height), SETTINGS)
    zero = jnp.zeros(term.omega.shape)
    start = itg.CoupledState(jnp.zeros(1), -jnp.sqrt(2 * term.g * height)[None], jnp.zeros(1), zero, zero, zero)
    start, _ = itg.consistent_state(term, start, dt=SETTINGS.dt)

    def observe(obs, s0, s1):  # the tire's work (closes over the term) and a step count (an integer, no cotangent)
        fn = term.contact(s1.z[0], s1.zd[0], s1.q, s1.v)[1]
        return {"work": obs["work"] + 0.5 * SETTINGS.dt * fn * (s0.zd[0] + s1.zd[0]), "steps": obs["steps"] + 1}

    def record(s, obs):
        return {"tire": term.contact(s.z[0], s.zd[0], s.q, s.v)[1], "steps": obs["steps"]}

    if solver is None:
        solver = itg.CoupledCacciolaMuscolino(rtol=SETTINGS.rtol, max_iterations=SETTINGS.max_iterations)
    end, obs, rec, flags = itg.integrate_coupled(
        term, solver, state0=start, dt=SETTINGS.dt, n_saves=SETTINGS.n_saves, save_every=SETTINGS.save_every,
        observe=observe, observed0={"work": jnp.zeros(()), "steps": jnp.array(0)}, record=record, adjoint=adjoint)
    return 1e-8 * jnp.sum(rec["tire"] ** 2) + 1e-2 * obs["work"] + 10.0 * end.z[0], (rec, flags)


P0 = (jnp.array(75_000.0), jnp.array(60.0), jnp.array(0.2))
STEPS = (10.0, 1e-3, 1e-5)  # central-difference steps of stiffness (N/m), mass (kg), height (m)


def central_differences(fn, params, steps):
    out = []
    for i, h in enumerate(steps):
        shift = [jnp.zeros(()) for _ in params]
        shift[i] = jnp.asarray(h)
        up = tuple(p + s for p, s in zip(params, shift))
        down = tuple(p - s for p, s in zip(params, shift))
        out.append(float((fn(up) - fn(down)) / (2 * h)))
    return np.array(out)


@pytest.fixture(scope="module")
def drop_gradients(gear):
    grads = {name: np.array(jax.jit(jax.grad(lambda p, a=a: drop_loss(p, gear, a)[0]))(P0))
             for name, a in ADJOINTS.items()}
    loss = jax.jit(lambda p: drop_loss(p, gear, itg.CheckpointAdjoint())[0])
    return grads, central_differences(loss, P0, STEPS)


@pytest.mark.slow  # four drop programs to compile (~110 s); the default suite checks the coupled DiscreteAdjoint
# against finite differences on the oscillator below and on the strut scenario (tests/test_scenario_oleo_strut.py)
def test_discrete_adjoint_of_the_drop_rig_matches_finite_differences_and_autodiff(drop_gradients):
    grads, fd = drop_gradients
    assert np.all(np.abs(fd) > 0)
    # both adjoints are exact derivatives of the discrete run up to the Newton tolerance (1e-11) and the
    # finite differences' own error (h^2 and round-off, about 1e-9 here)
    np.testing.assert_allclose(grads["discrete"], fd, rtol=2e-8)
    np.testing.assert_allclose(grads["checkpoint"], fd, rtol=5e-8)
    np.testing.assert_allclose(grads["discrete"], grads["checkpoint"], rtol=5e-8)
    # stored unknowns replay the same steps: the same reverse pass
    np.testing.assert_allclose(grads["stored"], grads["discrete"], rtol=1e-12)


@pytest.mark.slow  # two drop programs to compile (~60 s); the default suite checks CoupledETDRK4's adjoints on an
# oscillator (tests/test_integrators_coupled_explicit.py)
def test_discrete_adjoint_of_the_explicit_drop_matches_finite_differences(gear):
    solver = itg.CoupledETDRK4(rtol=SETTINGS.rtol, max_iterations=SETTINGS.max_iterations)
    grad = np.array(jax.jit(jax.grad(lambda p: drop_loss(p, gear, itg.DiscreteAdjoint(), solver)[0]))(P0))
    loss = jax.jit(lambda p: drop_loss(p, gear, itg.CheckpointAdjoint(), solver)[0])
    fd = central_differences(loss, P0, STEPS)
    assert np.all(np.abs(fd) > 0)
    np.testing.assert_allclose(grad, fd, rtol=2e-8)


def test_discrete_adjoint_leaves_the_forward_run_unchanged(gear):
    _, (rec_c, flags_c) = jax.jit(lambda p: drop_loss(p, gear, itg.CheckpointAdjoint()))(P0)
    _, (rec_d, flags_d) = jax.jit(lambda p: drop_loss(p, gear, itg.DiscreteAdjoint()))(P0)
    np.testing.assert_array_equal(rec_c["tire"], rec_d["tire"])
    np.testing.assert_array_equal(rec_d["steps"], SETTINGS.save_every * np.arange(1, SETTINGS.n_saves + 1))
    assert bool(flags_d.ok) and int(flags_d.first_failure) == -1
    assert int(flags_d.max_iterations) == int(flags_c.max_iterations)
    assert float(np.max(rec_d["tire"])) > 1e3  # the run is in contact: the loss sees the tire


# ----------------------------------------------------------------------------- a term with args and time
class LoadedOscillator(itg.AbstractCoupledTerm):
    """A mass on a cubic spring (rigid row) driving one mode through a spring: the load F sin(w t) is in ``args``."""

    omega: jax.Array
    zeta: jax.Array
    mass: jax.Array
    k_link: jax.Array
    n_rigid = property(lambda self: 1)

    def residual(self, t, end, coeffs, args):
        stretch = end.z[0] - end.q[0]
        link = self.k_link * (stretch + 50.0 * stretch**3)
        load = args["amplitude"] * jnp.sin(args["frequency"] * t)
        r_mass = end.zdd[0] + (link - load) / self.mass
        return jnp.stack([r_mass, end.n[0] - link])


def oscillator_loss(params, adjoint, recorded=True):
    """(amplitude, frequency, t0, link stiffness, mode frequency) -> the mean square of the recorded stretch
    (``recorded=False``: nothing recorded, the end state's energy-like square)."""
    amplitude, frequency, t0, k_link, omega = params
    term = LoadedOscillator(omega[None], jnp.array([0.02]), jnp.array(2.0), k_link)
    zero = jnp.zeros((1,))
    start = itg.CoupledState(jnp.array([0.01]), zero, zero, zero, zero, zero)
    args = {"amplitude": amplitude, "frequency": frequency}
    start, _ = itg.consistent_state(term, start, dt=1e-3, t=t0, args=args)
    end, _, rec, flags = itg.integrate_coupled(
        term, itg.CoupledCacciolaMuscolino(rtol=1e-12), state0=start, dt=1e-3, n_saves=40, save_every=5, t0=t0,
        args=args, record=(lambda s, o: s.z[0] - s.q[0]) if recorded else None, adjoint=adjoint)
    if not recorded:
        return jnp.sum(end.z**2 + 1e-3 * end.zd**2 + end.q**2), flags
    return jnp.mean(rec**2), flags


Q0 = (jnp.array(3.0), jnp.array(20.0), jnp.array(0.05), jnp.array(400.0), jnp.array(30.0))


def test_discrete_adjoint_reaches_args_and_the_start_time():
    grads = {name: np.array(jax.jit(jax.grad(lambda p, a=ADJOINTS[name]: oscillator_loss(p, a)[0]))(Q0))
             for name in ("checkpoint", "discrete")}
    loss = jax.jit(lambda p: oscillator_loss(p, itg.CheckpointAdjoint())[0])
    assert bool(jax.jit(lambda p: oscillator_loss(p, itg.DiscreteAdjoint())[1].ok)(Q0))
    fd = central_differences(loss, Q0, (1e-4, 1e-5, 1e-6, 1e-3, 1e-5))
    assert np.all(np.abs(fd) > 0)
    np.testing.assert_allclose(grads["discrete"], fd, rtol=1e-6)
    np.testing.assert_allclose(grads["discrete"], grads["checkpoint"], rtol=1e-9)


def test_discrete_adjoint_of_the_end_state_alone():
    """Nothing observed or recorded: the cotangent enters through the end state only."""
    grads = [np.array(jax.jit(jax.grad(lambda p, a=a: oscillator_loss(p, a, recorded=False)[0]))(Q0))
             for a in (itg.CheckpointAdjoint(), itg.DiscreteAdjoint())]
    assert np.all(np.abs(grads[0]) > 0)
    np.testing.assert_allclose(grads[1], grads[0], rtol=1e-9)


def test_discrete_adjoint_is_reverse_mode_only_and_adjoint_is_checked():
    with pytest.raises(TypeError, match="custom_vjp"):
        jax.jvp(lambda a: oscillator_loss((a,) + Q0[1:], itg.DiscreteAdjoint())[0], (Q0[0],), (jnp.array(1.0),))
    with pytest.raises(TypeError, match="adjoint"):
        oscillator_loss(Q0, "discrete")
