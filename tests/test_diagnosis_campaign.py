"""The diagnosis on recordings as a test campaign delivers them (issue 20).

Parsimony (a two-parameter law that reduces to a one-parameter one is reported
as the simpler law), honest limits (an effect outside the vocabulary, simulated
here by this file's own Bouc-Wen integrator, is reported ``explained: false``),
two effects at two DOFs, and accelerometer-only recordings.  Synthetic stand-in
recordings; every case has the shapes of ``test_diagnosis_recovery`` (2 modes,
3 DOFs, 1600 + 800 training samples, 800 held out), so one compiled fit serves
the module (the accelerometer case compiles its own).
"""

import json

import numpy as np
import pytest

import identification
import rom
from identification import _diagnosis_candidates as cand

N = 1600


def test_reduced_law_rule():
    s = {"y_max": 1e-3}
    assert cand.reduced_law("bilinear_stiffness", {"gap": 1e-7, "k_contact": 5e3}, s) == \
        ("linear_stiffness", {"k": 5e3})
    assert cand.reduced_law("bilinear_stiffness", {"gap": 4e-4, "k_contact": 5e3}, s) is None
    assert cand.reduced_law("bilinear_stiffness", {"gap": 2e-3, "k_contact": 5e3}, s) == ("none", {})
    assert cand.reduced_law("cubic_stiffness", {"k3": 1.0}, s) is None
    # theta_for inverts scale x transform
    sc = {"k_eff": 2e3, "y_max": 1e-3, "m_eff": 1.0, "c_eff": 40.0, "v_max": 0.05, "y_rms": 4e-4, "v_rms": 0.02}
    for law, params in [("linear_stiffness", {"k": -300.0}), ("bilinear_stiffness", {"gap": 3e-4, "k_contact": 1e3}),
                        ("coulomb_friction", {"force": 0.2})]:
        th = cand.theta_for(law, params, sc)
        vals = cand.law_scale(law, sc) * np.asarray(cand._transform(law, th[: len(params)]))
        np.testing.assert_allclose(vals, list(params.values()), rtol=1e-10)


@pytest.mark.slow  # 2-4 min each on 2 cores (a joint K-term output-error fit compiles per case)
def test_parsimony_one_parameter_law_reported():
    """A linear stiffness at a DOF; the library offers it and the contact law (which reduces to it at gap 0)."""
    case = identification.concealed_case(21, "linear_stiffness", n_modes=2, n_samples=N, noise=0.005)
    diag = identification.diagnose(case["train"], case["validation"], case["model"],
                                   laws=("bilinear_stiffness", "linear_stiffness"), progress=None, synthetic=True)
    assert [c.name for c in diag.missing_physics] == ["linear_stiffness"]
    top = diag.missing_physics[0]
    assert top.dof == case["dof"]
    assert top.parameters["k"] == pytest.approx(case["parameters"]["k"], rel=0.03)
    # ranking follows BIC: the first-round list is sorted by it, the reported law is its best
    bics = [c.bic for c in diag.candidates]
    assert bics == sorted(bics) and diag.candidates[0].name == "linear_stiffness"
    assert diag.explained


def _bouc_wen_recordings(case, k_h, z_max, noise, seed):
    """This test's own simulation: the linear model + a Bouc-Wen hysteretic force (n = 1) at one DOF.

    f = -k_h z,  z' = A v - beta |v| z - gamma v |z| with A = 1, beta = gamma:  z' = v - beta (|v| z + v |z|),
    z saturating at 1 / (2 beta) = z_max.  Classical RK4 on (q, q', z), 8 steps per sample.
    """
    model, dof = case["model"], case["dof"]
    phi = np.asarray(model.phi)
    row = phi[model.dof_index(dof)]
    om, ze = np.asarray(model.omega), np.asarray(model.zeta)
    beta = 1.0 / (2.0 * z_max)
    rng = np.random.default_rng(seed)
    l = om.size
    sub = 8

    def rhs(x, p):
        q, v, z = x[:l], x[l:2 * l], x[2 * l]
        vd = row @ v
        a = p - 2 * ze * om * v - om**2 * q - row * (k_h * z)
        zd = vd - beta * (abs(vd) * z + vd * abs(z))
        return np.concatenate([v, a, [zd]])

    out = []
    for rec in case["train"] + case["validation"]:
        f = rec.force_matrix(model.dofs)
        p_all = f @ phi
        h = rec.dt / sub

        x = np.zeros(2 * l + 1)
        ys = np.zeros((f.shape[0], model.n_dofs))
        for k in range(1, f.shape[0]):
            for j in range(sub):
                pa = p_all[k - 1] + (j / sub) * (p_all[k] - p_all[k - 1])
                pm = p_all[k - 1] + ((j + 0.5) / sub) * (p_all[k] - p_all[k - 1])
                pb = p_all[k - 1] + ((j + 1) / sub) * (p_all[k] - p_all[k - 1])
                k1 = rhs(x, pa)
                k2 = rhs(x + 0.5 * h * k1, pm)
                k3 = rhs(x + 0.5 * h * k2, pm)
                k4 = rhs(x + h * k3, pb)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            ys[k] = phi @ x[:l]
        ys = ys + rng.normal(size=ys.shape) * noise * ys.std(axis=0)
        out.append(rom.Recording(rec.t, rec.inputs, {d: ys[:, i] for i, d in enumerate(model.dofs)},
                                 comments=["synthetic stand-in: Bouc-Wen hysteresis (test's own simulation)"]))
    return out[:2], out[2:]


@pytest.mark.slow  # 2-4 min each on 2 cores (a joint K-term output-error fit compiles per case)
def test_out_of_vocabulary_hysteresis_is_not_explained(tmp_path):
    case = identification.concealed_case(23, "none", n_modes=2, n_samples=N, noise=0.005, dof_index=1)
    case["dof"] = case["model"].dofs[1]
    s = case["scales"]
    train, val = _bouc_wen_recordings(case, k_h=0.6 * s["k_eff"], z_max=0.3 * s["y_max"], noise=0.005, seed=5)
    diag = identification.diagnose(train, val, case["model"], laws=("coulomb_friction", "linear_stiffness",
                                                                    "viscous_damping"),
                                   progress=None, synthetic=True)
    d = diag.to_dict()
    assert d["explained"] is False
    assert d["residual_over_noise"] > 2.0  # well above the noise floor (1 = noise only)
    assert d["baseline"]["nrmse_validation"] > d["augmented"]["nrmse_validation"]  # partly explained
    u = d["unexplained"]
    assert u["dof"] in case["model"].dofs and u["windows_s"] and u["nrmse_above_noise"] > 0
    assert "## Unexplained" in diag.report()
    figs = diag.plots()
    assert "unexplained" in figs
    json.dumps(d)  # serialisable


@pytest.mark.slow  # 2-4 min each on 2 cores (a joint K-term output-error fit compiles per case)
def test_two_effects_at_two_dofs(tmp_path):
    # seed 34: the two DOFs' mode-shape rows are far from parallel (|cos| 0.14), so the DOFs are identifiable
    # (with parallel rows a law at one DOF is the same law at the other, rescaled)
    case = identification.concealed_case(34, "cubic_stiffness", n_modes=2, n_samples=N, noise=0.005,
                                         second="viscous_damping")
    diag = identification.diagnose(case["train"], case["validation"], case["model"],
                                   laws=("cubic_stiffness", "viscous_damping", "linear_stiffness"),
                                   progress=None, synthetic=True)
    found = {(c.name, c.dof) for c in diag.missing_physics}
    assert found == {("cubic_stiffness", case["dof"]), ("viscous_damping", case["second_dof"])}
    assert diag.explained and diag.residual_over_noise < 1.22
    aug = {(e.law, e.dof): e.parameters for e in diag.augmented.extra_forces}
    assert aug[("cubic_stiffness", case["dof"])]["k3"] == pytest.approx(case["parameters"]["k3"], rel=0.05)
    assert aug[("viscous_damping", case["second_dof"])]["c"] == pytest.approx(case["second_parameters"]["c"],
                                                                              rel=0.1)
    path = rom.save_augmented(tmp_path / "augmented.json", diag.augmented)
    laws = [e["law"] for e in json.loads(path.read_text())["extra_forces"]]
    assert sorted(laws) == ["cubic_stiffness", "viscous_damping"]
    d = diag.to_dict()
    assert [m["name"] for m in d["missing_physics"]] == [c.name for c in diag.missing_physics]
    assert d["explained"] is True and "alternatives" in d


@pytest.mark.slow  # 2-4 min each on 2 cores (a joint K-term output-error fit compiles per case)
def test_accelerometer_only():
    case = identification.concealed_case(11, "cubic_stiffness", n_modes=2, n_samples=N, noise=0.01, measured="a")
    assert not case["train"][0].outputs and case["train"][0].accelerations
    # the no-model path identifies the linear baseline from the accelerations (accelerance FRF)
    base = identification.identify_baseline(case["train"], progress=lambda *_: None)
    np.testing.assert_allclose(np.sort(np.asarray(base.frequencies_hz)),
                               np.sort(np.asarray(case["model"].frequencies_hz)), rtol=0.05)
    diag = identification.diagnose(case["train"], case["validation"], case["model"],
                                   laws=("cubic_stiffness", "linear_stiffness"), progress=None, synthetic=True)
    assert diag.named == "cubic_stiffness" and diag.missing_physics[0].dof == case["dof"]
    assert diag.missing_physics[0].parameters["k3"] == pytest.approx(case["parameters"]["k3"], rel=0.05)
    assert diag.explained
    assert all(c.startswith("a:") for c in diag.channels)


@pytest.mark.slow  # two compiles of the batched fit (~1-2 min on 2 loaded cores)
def test_batched_lanes_split_over_devices_give_each_lane_its_own_fit():
    """Screening lanes in one wide call, split over the local devices and padded, against one lane per call.

    Every lane's Levenberg-Marquardt fit must be the one it gets alone (the speed-up of issue 20 point 8 may
    not change any result), and the best lane names the concealed cubic stiffness at its DOF with its value.
    """
    import jax
    import jax.numpy as jnp

    from identification import _diagnosis as dmod
    from identification import _diagnosis_views as views
    from identification._augmented import simulate_augmented

    case = identification.concealed_case(21, "cubic_stiffness", n_modes=2, n_samples=N, noise=0.005)
    model, recs = case["model"], case["train"]
    dt = recs[0].dt
    _, sel, ys = dmod._output_matrix(model, recs)
    forces = [r.force_matrix(model.dofs) for r in recs]
    loads = [model.modal_load(jnp.asarray(f)) for f in forces]
    sigma = np.sqrt(np.mean([views.noise_std(y, dt) ** 2 for y in ys], axis=0))
    resp = [simulate_augmented(model, f, dt) for f in forces]
    scales = cand.dof_scales(model, [np.asarray(r.y) for r in resp], [np.asarray(r.v @ model.phi.T) for r in resp])
    problem = cand.FitProblem(model, dt, loads, ys, [], [], sel, sigma, scales, n_slots=2)
    lanes = cand.lanes_for(problem, "cubic_stiffness", model.dofs, cand.empty_lane(problem), 0)  # 3 DOFs x 4 starts
    free = problem.layout().free([0])
    n_dev = len(jax.local_devices())
    wide = cand.BatchFitter(problem, n_lanes=16 * n_dev, n_free=free.size).fit(lanes, free, 12)  # padded 12 -> 16 n_dev
    alone = cand.BatchFitter(problem, n_lanes=1, n_free=free.size, n_dev=1)
    picks = [0, 5, len(lanes) - 1]
    one = [alone.fit([lanes[i]], free, 12) for i in picks]
    for j, i in enumerate(picks):
        np.testing.assert_allclose(wide[0][i], one[j][0][0], rtol=1e-9, atol=1e-12)  # full parameter vector
        np.testing.assert_allclose(wide[1][i], one[j][1][0], rtol=1e-9)  # chi2 and per-channel errors
        assert wide[3][i] == one[j][3][0]  # LM steps
    best = int(np.nanargmin(wide[1][:, 0]))
    assert lanes[best]["dofs"][0] == case["dof"]
    c = cand.candidate_from_lane(problem, lanes[best], wide[0][best], wide[1][best], wide[2][best], wide[3][best], free)
    assert c.parameters["k3"] == pytest.approx(case["parameters"]["k3"], rel=0.1)
