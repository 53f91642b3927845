"""DiscreteAdjoint with the explicit solver (ETDRK4): modal terms, state terms with internal states, load_fn.

References: the gradients of CheckpointAdjoint (autodiff through the same steps: equal to rounding)
and central finite differences of the loss, per parameter along a random direction.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import integrators as itg

OMEGA = jnp.array([2 * np.pi * 2.0, 2 * np.pi * 9.0])
ZETA = jnp.array([0.02, 0.05])


def _loads(n, dt, cases=()):
    t = np.arange(n) * dt
    x = np.stack([np.sin(2 * np.pi * 1.3 * t), 0.5 * np.cos(2 * np.pi * 4.1 * t)], 1) * 40.0
    return jnp.asarray(x.reshape(x.shape + (1,) * len(cases)) * np.linspace(0.8, 1.2, int(np.prod(cases))))


def _rel(a, b):
    return float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b)))


def _check_gradients(loss, params, h=1e-5, fd_rtol=1e-5):
    """DiscreteAdjoint's gradient of ``loss(params, adjoint)`` against CheckpointAdjoint's and central differences.

    One direction per parameter (random, scaled by the parameter), every loss of the differences in one
    vmapped run (one compilation)."""
    ours = jax.jit(jax.grad(lambda p: loss(p, itg.DiscreteAdjoint())))(params)
    auto = jax.jit(jax.grad(lambda p: loss(p, itg.CheckpointAdjoint())))(params)
    rng = np.random.default_rng(3)
    names = sorted(params)
    directions = {n: jnp.asarray(rng.standard_normal(jnp.shape(params[n]))) * jnp.where(params[n] == 0, 1.0, params[n])
                  for n in names}
    shifted = [{m: params[m] + (s * h * directions[m] if m == n else 0.0) for m in names}
               for n in names for s in (1.0, -1.0)]
    losses = jax.jit(jax.vmap(lambda p: loss(p, itg.CheckpointAdjoint())))(
        jax.tree.map(lambda *x: jnp.stack(x), *shifted))
    for i, n in enumerate(names):
        assert _rel(ours[n], auto[n]) < 1e-10, (n, ours[n], auto[n])
        fd = (losses[2 * i] - losses[2 * i + 1]) / (2 * h)
        directional = jnp.sum(ours[n] * directions[n])
        assert abs(float(directional / fd) - 1) < fd_rtol, (n, float(directional), float(fd))


def test_modal_term_gradients_wrt_modes_loads_initial_state_and_a_force_parameter():
    """A cubic force (its coefficient closed over), three substeps per save interval (the re-run)."""
    dt, n = 0.01, 30

    def loss(p, adjoint):
        term = itg.ModalTerm(p["omega"], p["zeta"], lambda t, q, a: -p["k"] * q**3 - 0.3 * p["k"] * q[::-1] * q)
        sol = itg.integrate(term, itg.ETDRK4(), loads=p["loads"], dt_save=dt, q0=p["q0"], v0=p["v0"], substeps=3,
                            adjoint=adjoint)
        return jnp.sum(sol.q**2) + 1e-3 * jnp.sum(sol.v**2)

    params = {"omega": OMEGA, "zeta": ZETA, "loads": _loads(n, dt) * 5e-3, "q0": jnp.array([0.2, -0.05]),
              "v0": jnp.array([0.3, 1.0]), "k": jnp.asarray(300.0)}
    _check_gradients(loss, params)


def test_state_term_gradients_wrt_internal_state_start_law_parameters_and_args():
    """A Bouc-Wen-like joint on mode 1 (f = -k z, z' = v1 - beta |v1| z), two cases on a trailing axis,
    one substep (no re-run: the save-time states are the steps' starts); the load's scale comes in args."""
    dt, n = 0.004, 60

    def loss(p, adjoint):
        def rhs(t, q, v, z, load, a):
            f = jnp.zeros_like(q).at[0].add(-p["k"] * z[0])
            return a["scale"] * load + f, (v[0] - p["beta"] * jnp.abs(v[0]) * z[0])[None]

        term = itg.StateTerm(p["omega"], ZETA, rhs, internal=1)
        sol = itg.integrate(term, itg.ETDRK4(), loads=_loads(n, dt, (2,)), dt_save=dt, z0=p["z0"],
                            args={"scale": p["scale"]}, adjoint=adjoint)
        return jnp.sum(sol.q[:, 0] ** 2) + jnp.sum(sol.z**2)

    params = {"omega": OMEGA, "z0": jnp.array([[0.01, -0.02]]), "k": jnp.asarray(60.0), "beta": jnp.asarray(40.0),
              "scale": jnp.asarray(1.5)}
    _check_gradients(loss, params)


@pytest.mark.parametrize("stateful", [False, True])
def test_load_fn_gradients_wrt_its_parameters_start_time_and_sample_interval(stateful):
    """A sine load of fewer case axes than the run (its amplitude in args, its frequency closed over), for a
    modal term and for a state term with a first-order lag state (z' = (v1 - z) / tau, f = -c z)."""
    n, substeps = 40, 2

    def loss(p, adjoint):
        def load(t, a):
            return jnp.array([[1.0], [-0.4]]) * a["amp"] * jnp.sin(p["w"] * t)  # (l, 1): broadcast over the cases

        if stateful:
            def rhs(t, q, v, z, load_t, a):
                return load_t + jnp.zeros_like(q).at[0].add(-3.0 * z[0]), ((v[0] - z[0]) / p["tau"])[None]

            term = itg.StateTerm(OMEGA, ZETA, rhs, internal=1)
        else:
            term = itg.ModalTerm(OMEGA, ZETA, lambda t, q, a: -p["tau"] * 1e3 * q**3)
        sol = itg.integrate(term, itg.ETDRK4(), load_fn=load, n_save=n, dt_save=p["dt_save"], t0=p["t0"],
                            q0=jnp.array([[0.0, 0.01, 0.02], [0.0, 0.0, -0.01]]), substeps=substeps,
                            args={"amp": p["amp"]}, adjoint=adjoint)
        return jnp.sum(sol.q**2) * 1e3 + (jnp.sum(sol.z**2) if stateful else 0.0)

    params = {"amp": jnp.asarray(2.0), "w": jnp.asarray(9.0), "t0": jnp.asarray(0.13), "dt_save": jnp.asarray(0.01),
              "tau": jnp.asarray(0.05)}
    _check_gradients(loss, params)


def test_restart_gradients_wrt_the_restart_state_internal_state_start_and_a_law_parameter():
    """Two records in one scan (a restart at sample 25 from a given q, v with z back at z0): the restart's
    state takes the cotangent of the stepped state it replaces, z0 collects it from both starts."""
    dt, n, k = 0.004, 50, 25

    def loss(p, adjoint):
        def rhs(t, q, v, z, load, a):
            return load + jnp.zeros_like(q).at[0].add(-p["k"] * z[0]), (v[0] - 40.0 * jnp.abs(v[0]) * z[0])[None]

        sol = itg.integrate(itg.StateTerm(OMEGA, ZETA, rhs, internal=1), itg.ETDRK4(), loads=_loads(n, dt),
                            dt_save=dt, z0=p["z0"], restarts=jnp.zeros(n, bool).at[k].set(True),
                            restart_q=jnp.zeros((n, 2)).at[k].set(p["rq"]),
                            restart_v=jnp.zeros((n, 2)).at[k].set(p["rv"]), substeps=2, adjoint=adjoint)
        return jnp.sum(sol.q[:, 0] ** 2) + jnp.sum(sol.z**2)

    params = {"rq": jnp.array([0.01, -0.002]), "rv": jnp.array([0.1, 0.05]), "z0": jnp.array([0.003]),
              "k": jnp.asarray(60.0)}
    _check_gradients(loss, params)


def test_discrete_adjoint_holds_less_than_autodiff_through_every_stage():
    """Compiled temporary memory of the gradient, eight substeps per save interval: the reverse pass holds
    the save-time states and one interval's substep starts (one step's stages at a time), autodiff without
    checkpoints every stage of every substep (measured: 0.50 MB against 5.8 MB, 11.5x; both grow with the
    intervals, the latter also with the substeps)."""
    dt, n, substeps = 0.004, 200, 8

    def rhs(t, q, v, z, p, a):
        return p + jnp.zeros_like(q).at[0].add(-60.0 * z[0]), (v[0] - 40.0 * jnp.abs(v[0]) * z[0])[None]

    loads = _loads(n, dt, (16,))

    def temp_bytes(adjoint):
        def loss(om):
            sol = itg.integrate(itg.StateTerm(om, ZETA, rhs, internal=1), itg.ETDRK4(), loads=loads, dt_save=dt,
                                substeps=substeps, adjoint=adjoint)
            return jnp.sum(sol.q[-1] ** 2)

        return jax.jit(jax.grad(loss)).lower(OMEGA).compile().memory_analysis().temp_size_in_bytes

    ours, unchecked = temp_bytes(itg.DiscreteAdjoint()), temp_bytes(itg.CheckpointAdjoint(checkpoint=False))
    carry_bytes = 8 * (2 + 2 + 1) * 16  # (q, v, z) of the 16 cases
    assert unchecked > 5 * ours, (ours, unchecked)
    assert ours < 8 * n * carry_bytes, ours  # a few carries per save interval, not per substep
