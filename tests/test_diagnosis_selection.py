"""Selection rounds of the multi-effect diagnosis: a law at a DOF is chosen at most once (issue 20, point 2).

Function-level and fast (no LM fit, nothing compiled): the candidate set of a later round and the parsimony
rule, on a two-DOF problem whose model already holds a Coulomb friction at DOF "b".
"""

import numpy as np
import pytest

import rom
from identification import _diagnosis as diag
from identification import _diagnosis_candidates as cand

rom.configure()


def _problem(n_slots=2):
    model = rom.ModalROM([20.0, 50.0], [0.02, 0.03], [[0.3, 0.2], [0.1, -0.4]], ["a", "b"])
    t = np.arange(400) * 2e-3
    y = np.column_stack([1e-3 * np.sin(20 * t), 5e-4 * np.sin(50 * t)])
    v = np.column_stack([2e-2 * np.cos(20 * t), 2.5e-2 * np.cos(50 * t)])
    sel = np.array([0, 1])  # y:a, y:b
    return cand.FitProblem(model, 2e-3, [np.zeros((t.size, 2))], [y], [], [], sel, np.full(2, 1e-5),
                           cand.dof_scales(model, [y], [v]), n_slots=n_slots)


def _with(problem, lane, slot, law, dof, params):
    out = cand.with_term(problem, lane, slot, law, dof, cand.theta_for(law, params, problem.dof_scales[dof]))
    out["newest"] = slot
    return out


def _coulomb_at_b(problem):
    s = problem.dof_scales["b"]
    return _with(problem, cand.empty_lane(problem), 0, "coulomb_friction", "b", {"force": 0.2 * s["k_eff"] * s["y_rms"]})


def _pairs(lane):
    return [(law, d) for law, d in zip(lane["laws"], lane["dofs"]) if law != "none"]


def test_later_round_screens_only_pairs_the_model_lacks():
    problem = _problem()
    held = _coulomb_at_b(problem)
    per_law = diag._screening_lanes(problem, cand.FITTED_LAWS, ["a", "b"], held, slot=1)
    screened = {(law, ln["dofs"][1]) for law, lanes in per_law for ln in lanes}
    every = {(law, d) for law in cand.FITTED_LAWS for d in ("a", "b")}
    assert screened == every - {("coulomb_friction", "b")}
    for law, lanes in per_law:
        # every start of the law at each new DOF, the held term kept in its slot, the new one marked newest
        assert len(lanes) == len(cand._starts(law)) * len({ln["dofs"][1] for ln in lanes})
        for ln in lanes:
            assert ln["newest"] == 1 and ln["laws"][0] == "coulomb_friction" and ln["dofs"][0] == "b"
            assert len(set(_pairs(ln))) == len(_pairs(ln)) == 2
    # nothing left to add: the round has no lanes (the loop then stops)
    assert diag._screening_lanes(problem, ("coulomb_friction",), ["b"], held, slot=1) == []


class _StillFitter:
    """Returns every lane at its starting parameters with one misfit: the selection logic without any LM."""

    def __init__(self, problem, chi2):
        self.problem, self.chi2 = problem, chi2

    def fit(self, lanes, free_idx, max_steps):
        n, n_out = len(lanes), self.problem.n_out
        m = np.r_[self.chi2, np.nan, np.ones(n_out), np.full(n_out, np.nan)]
        return np.stack([ln["theta"] for ln in lanes]), np.tile(m, (n, 1)), np.ones(n, bool), np.zeros(n, int)


def _fit(problem, lane, chi2):
    m = np.r_[chi2, np.nan, np.ones(problem.n_out), np.full(problem.n_out, np.nan)]
    free = problem.layout().free([0, 1])
    return cand.candidate_from_lane(problem, lane, lane["theta"], m, True, 0, free)


@pytest.mark.parametrize("dof", ["a", "b"])
def test_parsimony_never_adds_a_law_the_model_holds(dof):
    problem = _problem()
    held = _coulomb_at_b(problem)
    s = problem.dof_scales[dof]
    # a Bouc-Wen that yields at once with a negligible elastic share is a Coulomb friction of force (1 - alpha) k z_u
    bw = {"k": s["k_eff"], "alpha": 0.01, "beta": 30.0 / s["y_max"], "gamma": 0.0}
    assert cand.reduced_law("bouc_wen", bw, s)[0] == "coulomb_friction"
    cubic = _fit(problem, _with(problem, held, 1, "cubic_stiffness", "a", {"k3": 1e3}), 900.0)
    fits = [_fit(problem, _with(problem, held, 1, "bouc_wen", dof, bw), 800.0), cubic]
    kept = diag._apply_parsimony(problem, _StillFitter(problem, 850.0), fits, problem.layout().free([0, 1]), 1, 1)
    for c in kept:
        assert len(set(_pairs(c.lane))) == len(_pairs(c.lane))  # no (law, DOF) twice in any candidate
    got = {(c.name, c.dof, c.reduced_from) for c in kept}
    if dof == "b":  # the Coulomb friction at b is in the model already: the reduced candidate adds nothing
        assert got == {("cubic_stiffness", "a", None)}
    else:  # at a it is a new law, reported as the simpler one
        assert got == {("cubic_stiffness", "a", None), ("coulomb_friction", "a", "bouc_wen")}
        (red,) = [c for c in kept if c.name == "coulomb_friction"]
        assert red.parameters["force"] == pytest.approx((1 - bw["alpha"]) * bw["k"] / bw["beta"], rel=1e-9)


def test_previous_round_best_fits_are_refitted_from_their_values():
    """A round screens with the chosen terms fixed; its joint refits also take the previous round's best
    unaccepted (law, DOF) pairs from their fitted values, skipping pairs the model or the round holds."""
    problem = _problem()
    held = _coulomb_at_b(problem)
    empty = cand.empty_lane(problem)
    s_a, s_b = problem.dof_scales["a"], problem.dof_scales["b"]
    # the previous round's joint fits, ranked (its law in slot 0), the accepted Coulomb friction at b left out
    previous = [_fit(problem, _with(problem, empty, 0, law, d, p), 1e3 + i) for i, (law, d, p) in enumerate([
        ("cubic_stiffness", "b", {"k3": 2.0 * s_b["k_eff"] / s_b["y_max"] ** 2}),
        ("coulomb_friction", "b", {"force": 0.1 * s_b["k_eff"] * s_b["y_rms"]}),
        ("viscous_damping", "a", {"c": 0.03 * s_a["c_eff"]}),
        ("linear_stiffness", "a", {"k": -0.2 * s_a["k_eff"]}),
        ("mass_change", "a", {"m": 0.1 * s_a["m_eff"]})])]
    screened = _with(problem, held, 1, "cubic_stiffness", "b", {"k3": 1.0})  # this round refits it already
    carried = diag._carried_lanes(problem, previous, [held, screened], 1, 2)
    fits = [_fit(problem, ln, 1e3) for ln in carried]
    assert [(c.name, c.dof) for c in fits] == [("viscous_damping", "a"), ("linear_stiffness", "a")]
    assert fits[0].parameters["c"] == pytest.approx(previous[2].parameters["c"], rel=1e-12)
    assert fits[1].parameters["k"] == pytest.approx(previous[3].parameters["k"], rel=1e-12)
    for ln in carried:  # in the new slot of the model so far, the held term at its own values
        assert ln["newest"] == 1 and _pairs(ln)[0] == ("coulomb_friction", "b")
        np.testing.assert_array_equal(ln["theta"][:cand.P_MAX], held["theta"][:cand.P_MAX])



def test_later_rounds_segments_start_from_the_model_so_far():
    """A later round screens from the model so far: ``lane_states`` (the switched fit's own free run) gives the
    states of the augmented model (checked against ``simulate_augmented``, a separate integration path), and the
    screening segments cut from a recording of that model start from its states there."""
    from identification._augmented import simulate_augmented

    small = _problem()
    model, dt = small.model, small.dt
    t = np.arange(1200) * dt
    force = np.column_stack([np.sin(25 * t) * np.minimum(t / 0.1, 1.0), 0.5 * np.sin(47 * t)])
    lane = _coulomb_at_b(small)
    truth = simulate_augmented(_fit(small, lane, 1.0).augmented(model), force, dt)
    y = np.asarray(truth.y)[:, small.sel]  # the recording: the augmented model's own output
    problem = cand.FitProblem(model, dt, [model.modal_load(force)], [y], [], [], small.sel, small.sigma,
                              small.dof_scales, n_slots=2)
    ((q, v, out),) = cand.lane_states(problem, lane["theta"], lane)
    for got, ref in ((q, truth.q), (v, truth.v), (out, y)):
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9 * float(np.max(np.abs(ref))))
    seg = cand.segment_problem(problem, [q], [v], [out], budget=300, n_segments=2)
    assert seg is not None and len(seg.y_train) == 2 and seg.start_train is not None
    assert seg.start_train[0] is None  # the first segment starts at t = 0 from rest, like the record
    s = t.size - seg.y_train[1].shape[0]  # the last one ends with the record
    np.testing.assert_allclose(seg.y_train[1], y[s:])
    q0, v0 = seg.start_train[1]  # the model's state there (its output is the recording: no start correction)
    np.testing.assert_allclose(q0, q[s], rtol=1e-6, atol=1e-9 * float(np.max(np.abs(q))))
    np.testing.assert_allclose(v0, v[s], rtol=1e-6, atol=1e-9 * float(np.max(np.abs(v))))


def test_freeing_a_held_linear_parameter_is_refused():
    problem = _problem()  # refit_linear=False: frequencies, damping and input scale are held
    L = problem.layout()
    fitter = cand.BatchFitter(problem, n_lanes=1, n_free=L.free([0], lin=True).size, n_dev=1)
    with pytest.raises(ValueError, match="free_idx"):
        fitter.fit([_coulomb_at_b(problem)], L.free([0], lin=True), 1)


@pytest.mark.slow  # two compiles of the switched integrator's Jacobian (12-45 s on 2 cores, load-dependent)
def test_held_linear_parameters_give_the_same_run_and_term_jacobian():
    """With ``refit_linear=False`` the frequencies, damping and input scale are read from the lane's values,
    not from the free vector (no tangents through them): the free run and the Jacobian in the free term
    parameters are those of the ``refit_linear=True`` residual at the same point."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    held = _problem()
    t = np.arange(held.y_train[0].shape[0]) * held.dt
    force = np.column_stack([np.sin(25 * t), 0.5 * np.sin(47 * t)])
    held = dataclasses.replace(held, loads_train=[np.asarray(held.model.modal_load(force))])
    refit = dataclasses.replace(held, refit_linear=True)
    lane = _coulomb_at_b(held)
    L = held.layout()
    theta = np.array(lane["theta"], float)
    theta[L.lin] = [0.05, -0.03, 0.2, -0.1]  # log-factors on omega and zeta away from the model's
    theta[L.scale] = 0.1
    free = jnp.asarray(L.free([0]))
    args = (jnp.asarray(theta), free, jnp.asarray(lane["law_idx"], jnp.int32), jnp.asarray(lane["rows"]),
            jnp.asarray(lane["scales"]), jnp.asarray(lane["eps"]))
    x = jnp.asarray(theta)[free]
    out = []
    for p in (held, refit):
        fn = cand._residual_from_data(cand._problem_data(p), "train", cand._static(p))
        out.append(jax.jit(lambda x, a, fn=fn: (fn(x, a), jax.jacfwd(fn)(x, a)))(x, args))
    (r_h, J_h), (r_r, J_r) = out
    assert float(jnp.max(jnp.abs(r_r))) > 1.0  # the linear changes move the run away from the recording
    np.testing.assert_allclose(r_h, r_r, rtol=1e-12, atol=1e-12 * float(jnp.max(jnp.abs(r_r))))
    np.testing.assert_allclose(J_h, J_r, rtol=1e-10, atol=1e-10 * float(jnp.max(jnp.abs(J_r))))
