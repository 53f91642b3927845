"""Bouc-Wen hysteresis in the diagnosis vocabulary (issue 20, point 6).

The law (rom._extra_forces): f = -(alpha k y + (1 - alpha) k z), z' = v - beta |v| z - gamma v |z|
(A = 1, n = 1).  Its state z is stepped with the modal state in the augmented ETDRK4 stages.
References: an independent fine-step solve_ivp of the same ODE, the closed-form n = 1 loop
(exponential branches in y, rate-independent), and the exact reductions of the law.
"""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import identification
import rom
from identification._augmented import integrate_terms
from identification._diagnosis_candidates import P_MAX, SWITCH_LAWS, _transform, law_scale, reduced_law, theta_for

OM, ZE = 2 * np.pi * 3.0, 0.02
K, ALPHA, Z_U = 0.5 * OM**2, 0.2, 0.02
BETA, GAMMA = 0.6 / Z_U, 0.4 / Z_U


def _oscillator(**params):
    m = rom.ModalROM(np.array([OM]), np.array([ZE]), np.array([[1.0]]), ["j:z"])
    p = dict(k=K, alpha=ALPHA, beta=BETA, gamma=GAMMA) | params
    return m, rom.AugmentedROM(m, [rom.ExtraForce("bouc_wen", "j:z", **p)])


def _force(dt, n, amp=0.05, f_hz=2.5):
    t = np.arange(n) * dt
    return t, (amp * OM**2 * np.sin(2 * np.pi * f_hz * t) * np.minimum(t / 2, 1.0))[:, None]


def test_bouc_wen_against_fine_step_reference():
    """simulate_augmented (q, v, z in one ETDRK4 scan) vs scipy DOP853 at rtol 1e-10 on the same ODE."""
    m, aug = _oscillator()
    dt, n = 1 / 300, 3000
    t, f = _force(dt, n)

    def rhs(tt, x):
        q, v, z = x
        fe = -(ALPHA * K * q + (1 - ALPHA) * K * z)
        return [v, np.interp(tt, t, f[:, 0]) - 2 * ZE * OM * v - OM**2 * q + fe,
                v - BETA * abs(v) * z - GAMMA * v * abs(z)]

    ref = solve_ivp(rhs, (0, t[-1]), [0, 0, 0], t_eval=t, rtol=1e-10, atol=1e-13, method="DOP853", max_step=dt / 4)
    assert ref.success
    errs = []
    for s in (1, 2, 4):
        r = identification.simulate_augmented(aug, f, dt, substeps=s)
        errs.append(float(np.abs(np.asarray(r.q)[:, 0] - ref.y[0]).max() / np.abs(ref.y[0]).max()))
        if s == 1:
            assert np.abs(np.asarray(r.z)[:, 0] - ref.y[2]).max() < 2e-3 * Z_U
            assert np.abs(ref.y[2]).max() > 0.9 * Z_U  # the joint yields: the hysteretic branch is exercised
    assert errs[0] < 2e-4
    assert errs[2] < errs[1] < errs[0]  # converges with the step (order reduced by the |v|, |z| kinks)


def _branch(y_s, z_s, y_e, a, b):
    """Closed-form loading branch (v > 0) of the n = 1 law from (y_s, z_s) to y_e: (z(y_e), int z dy).

    dz/dy = 1 - b z for z < 0 (b = beta - gamma), 1 - a z for z >= 0 (a = beta + gamma).
    """
    area = 0.0
    y, z = y_s, z_s
    if z < 0:
        y0 = y - z if b == 0 else y + np.log(1 - b * z) / b  # where z crosses 0
        y1 = min(y0, y_e)
        d = y1 - y
        if b == 0:
            area += z * d + d**2 / 2
            z = z + d
        else:
            area += d / b + (z - 1 / b) * (1 - np.exp(-b * d)) / b
            z = 1 / b + (z - 1 / b) * np.exp(-b * d)
        y = y1
    if y < y_e:  # z >= 0: z = 1/a + (z - 1/a) exp(-a (y' - y))
        d = y_e - y
        area += d / a + (z - 1 / a) * (1 - np.exp(-a * d)) / a
        z = 1 / a + (z - 1 / a) * np.exp(-a * d)
    return z, area


def _closed_loop_area(y_min, y_max, beta, gamma):
    """int z dy around the steady loop between y_min and y_max (unloading = loading mirrored)."""
    a, b = beta + gamma, beta - gamma
    z_lo = 0.0
    for _ in range(200):  # fixed point of load-then-unload (a contraction)
        z_hi, _ = _branch(y_min, z_lo, y_max, a, b)
        z_back, _ = _branch(-y_max, -z_hi, -y_min, a, b)
        z_lo = -z_back
    z_hi, up = _branch(y_min, z_lo, y_max, a, b)
    _, down = _branch(-y_max, -z_hi, -y_min, a, b)
    return up + down


def test_dissipated_energy_per_cycle_is_the_closed_form_loop_area():
    """Steady forced response: work of the hysteretic force over one cycle = (1 - alpha) k x closed-form loop area."""
    _, aug = _oscillator()
    f_hz, per = 2.5, 240
    dt = 1 / (f_hz * per)
    n = 14 * per + 1
    _, f = _force(dt, n, f_hz=f_hz)
    r = identification.simulate_augmented(aug, f, dt, substeps=4)
    y = np.asarray(r.y)[-per - 1:, 0]
    z = np.asarray(r.z)[-per - 1:, 0]
    v = np.asarray(r.v)[-per - 1:, 0]
    assert np.sum(np.diff(np.sign(v)) != 0) == 2  # one loading and one unloading branch in the cycle
    work = (1 - ALPHA) * K * float(np.sum(0.5 * (z[1:] + z[:-1]) * np.diff(y)))  # J per unit modal mass
    closed = (1 - ALPHA) * K * _closed_loop_area(float(y.min()), float(y.max()), BETA, GAMMA)
    assert work > 0
    assert work == pytest.approx(closed, rel=5e-3)
    # and the loop is genuinely hysteretic: a sizeable share of the elastic-perfectly-plastic bound 4 z_u Y
    assert closed > 0.3 * (1 - ALPHA) * K * 4 * Z_U * 0.5 * (y.max() - y.min())


def test_reductions_and_switched_form():
    """alpha = 1 is a linear stiffness k exactly; the switched (traced-law) stepper matches simulate_augmented."""
    m, aug1 = _oscillator(alpha=1.0)
    dt, n = 1 / 300, 1200
    _, f = _force(dt, n)
    lin = rom.AugmentedROM(m, [rom.ExtraForce("linear_stiffness", "j:z", k=K)])
    y1 = np.asarray(identification.simulate_augmented(aug1, f, dt).y)
    yl = np.asarray(identification.simulate_augmented(lin, f, dt).y)
    assert np.abs(y1 - yl).max() < 1e-12 * np.abs(yl).max()
    s = {"y_max": 0.1, "k_eff": OM**2}
    assert reduced_law("bouc_wen", dict(k=K, alpha=0.99, beta=BETA, gamma=GAMMA), s) == ("linear_stiffness", {"k": K})
    assert reduced_law("bouc_wen", dict(k=K, alpha=0.3, beta=0.1, gamma=0.1), s)[0] == "linear_stiffness"
    fr = reduced_law("bouc_wen", dict(k=1e3 * OM**2, alpha=1e-6, beta=5e3, gamma=5e3), s)
    assert fr[0] == "coulomb_friction" and fr[1]["force"] == pytest.approx(1e3 * OM**2 / 1e4, rel=1e-5)
    assert reduced_law("bouc_wen", dict(k=K, alpha=ALPHA, beta=BETA, gamma=GAMMA), s) is None
    # the fitted form: theta_for inverts scale x transform (gamma = beta tanh(theta_3) keeps |gamma| <= beta)
    params = dict(k=K, alpha=ALPHA, beta=BETA, gamma=-0.5 * BETA)
    th = theta_for("bouc_wen", params, s)
    vals = law_scale("bouc_wen", s) * np.asarray(_transform("bouc_wen", jnp.asarray(th)))
    np.testing.assert_allclose(vals, list(params.values()), rtol=1e-10)

    # consistency check between our two steppers (traced law index vs the named law)
    _, aug = _oscillator()
    ref = identification.simulate_augmented(aug, f, dt)
    vals = np.zeros(P_MAX)
    vals[:4] = [K, ALPHA, BETA, GAMMA]
    q, _, z = integrate_terms(m.omega, m.zeta, m.gamma, SWITCH_LAWS, jnp.array([SWITCH_LAWS.index("bouc_wen")]),
                              jnp.asarray(vals)[None], m.phi[:1], jnp.zeros(1), m.modal_load(jnp.asarray(f)), dt)
    assert np.abs(np.asarray(q) - np.asarray(ref.q)).max() < 1e-12 * np.abs(np.asarray(ref.q)).max()
    assert np.abs(np.asarray(z) - np.asarray(ref.z)).max() < 1e-12 * Z_U


def test_drop_rig_refuses_a_hysteretic_law_clearly():
    gear = rom.synthetic_gear_rom()
    bw = rom.ExtraForce("bouc_wen", "wheel:z", k=1e5, alpha=0.5, beta=100.0, gamma=50.0)
    with pytest.raises(ValueError, match="internal state"):
        rom.DropRig.from_model(rom.AugmentedROM(gear, [bw]))


# -- the diagnosis: synthetic stand-in recordings (concealed_case), 2 modes, 3 DOFs, 1600 + 800 training samples,
# 800 held out, 2 % noise; both cases share shapes, so the fit compiles once for the two tests.
VOCAB = ("cubic_stiffness", "coulomb_friction", "bouc_wen")


def _diagnose(seed, law):
    case = identification.concealed_case(seed, law, n_modes=2, n_samples=1600, noise=0.02)
    diag = identification.diagnose(case["train"], case["validation"], case["model"], laws=VOCAB, progress=None,
                                   synthetic=True)
    return case, diag


@pytest.mark.slow  # ~7 min on 2 loaded cores (three fits compile); ~2 min on a quiet machine
def test_bouc_wen_joint_is_named_and_recovered():
    """Bouc-Wen joint (k, alpha, beta, gamma drawn by the generator): named over cubic and friction, parameters
    within 5 % (gamma 10 %), the repaired held-out residual consistent with the 2 % noise."""
    case, diag = _diagnose(21, "bouc_wen")
    assert [c.name for c in diag.missing_physics] == ["bouc_wen"]
    top = diag.missing_physics[0]
    assert top.dof == case["dof"]
    p, true = diag.augmented.extra_forces[0].parameters, case["parameters"]
    for name in ("k", "alpha", "beta"):
        assert p[name] == pytest.approx(true[name], rel=0.05), name
    assert p["gamma"] == pytest.approx(true["gamma"], rel=0.10)
    assert p["beta"] + p["gamma"] == pytest.approx(true["beta"] + true["gamma"], rel=0.05)  # 1 / yield displacement
    assert diag.explained and diag.residual_over_noise < 1.2
    assert diag.to_dict()["augmented"]["extra_forces"][0]["law"] == "bouc_wen"


@pytest.mark.slow  # as above (compiled once with the test before when run together)
def test_no_false_hysteresis_on_friction():
    """Coulomb friction (no hysteretic state): the diagnosis names friction, not Bouc-Wen."""
    case, diag = _diagnose(22, "coulomb_friction")
    assert [c.name for c in diag.missing_physics] == ["coulomb_friction"]
    assert diag.missing_physics[0].dof == case["dof"]
    assert diag.explained


def test_augmented_run_by_both_solvers_and_both_adjoints():
    """integrate_augmented's ``solver=`` and ``adjoint=``: the Bouc-Wen oscillator under CacciolaMuscolino
    converges to the ETDRK4 run (consistency check between our two solvers, at order 2); the gradient of a
    response loss in (k, alpha, beta) by DiscreteAdjoint equals CheckpointAdjoint's and central differences."""
    import jax

    import integrators as itg
    from identification._augmented import integrate_augmented

    m, _ = _oscillator()
    dt, n = 1 / 300, 600
    _, f = _force(dt, n)
    loads = jnp.asarray(f) @ jnp.asarray(m.phi)

    def response(values, solver=None, adjoint=None, substeps=1):
        q, _ = integrate_augmented(m.omega, m.zeta, m.gamma, ("bouc_wen",), (values,), jnp.ones((1, 1)), (0.0,),
                                   loads, dt, substeps, solver=solver, adjoint=adjoint)
        return q[:, 0]

    p0 = jnp.array([K, ALPHA, BETA, GAMMA])
    ref = np.asarray(response(p0, substeps=4))
    errs = [float(np.abs(np.asarray(response(p0, itg.CacciolaMuscolino(), substeps=s)) - ref).max()) for s in (2, 4)]
    assert errs[1] < 0.4 * errs[0] and errs[1] < 1e-3 * np.abs(ref).max()

    def loss(k_alpha_beta, adjoint=None):
        return jnp.sum(response(jnp.concatenate([k_alpha_beta, p0[3:]]), adjoint=adjoint) ** 2)

    x0 = p0[:3]
    g_d = np.asarray(jax.jit(jax.grad(lambda x: loss(x, itg.DiscreteAdjoint())))(x0))
    g_c = np.asarray(jax.jit(jax.grad(loss))(x0))
    loss_j = jax.jit(loss)
    steps = np.asarray(x0) * 1e-5
    fd = np.array([(float(loss_j(x0.at[i].add(h))) - float(loss_j(x0.at[i].add(-h)))) / (2 * h)
                   for i, h in enumerate(steps)])
    assert np.all(np.abs(fd) > 0)
    np.testing.assert_allclose(g_d, g_c, rtol=1e-9)
    np.testing.assert_allclose(g_d, fd, rtol=1e-5)
