"""Drop impact assembly (default suite): one batched run covers the energy balance, energy conservation
without damping, the closed-form linear rigid-gear limit, the validity guard and a flagged failing case."""

import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _drop_closed_form import closed_form_peak  # noqa: E402

import integrators as itg
import rom
from rom._drop import _touchdown, drop_term, index_result

FAST = rom.DropSettings(duration=0.3, dt=1e-4, save_every=5)
G = 9.80665


@pytest.fixture(scope="module")
def model():
    return rom.synthetic_gear_rom()


def _undamped(rig):
    """The rig without structural and tire damping and without the tire's lateral (slip) force: energy is conserved."""
    return eqx.tree_at(lambda r: (r.zeta, r.tire.vertical_damping, r.tire.lateral_stiffness_per_deg), rig,
                       (jnp.zeros(4), jnp.asarray(0.0), jnp.asarray(0.0)))


@pytest.fixture(scope="module")
def batch(model):
    """Six drops in one jit/vmap call: A, B, C; B undamped; B rigid linear gear; B softening (fails)."""
    base = rom.DropRig.from_model(model)
    undamped = _undamped(base)
    lin = base.linear()
    rigid = eqx.tree_at(lambda r: (r.wheel_shapes, r.participation), lin,
                        (jnp.zeros_like(lin.wheel_shapes), jnp.zeros_like(lin.participation)))
    # a = b = 0 as zero arrays (the batch needs one tree structure).
    rigid = rom.DropRig(rigid.omega, rigid.zeta, None if base.quadratic is None else 0 * base.quadratic,
                        0 * base.cubic, rigid.wheel_shapes, rigid.rotation_shapes, rigid.participation,
                        rigid.gear_mass, rigid.tire)
    soft = eqx.tree_at(lambda r: r.cubic, base, base.cubic.at[0, 0].set(-8e6))
    rigs = [base, base, base, undamped, rigid, soft]
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *rigs)
    c = rom.PAPER_DROP_CASES
    cases = [c["A"], c["B"], c["C"], c["B"], c["B"], c["B"]]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = rom.drop_test(stacked, cases, settings=FAST)
    return res, [str(w.message) for w in caught]


def test_paper_cases_are_table_4():
    c = rom.PAPER_DROP_CASES
    assert [float(c[k].mass) for k in "ABC"] == [120.0, 131.0, 136.0]
    assert [float(c[k].height) for k in "ABC"] == [0.136, 0.46, 0.46]
    assert [float(c[k].attitude_deg) for k in "ABC"] == [0.0, 0.0, 12.0]
    assert [float(c[k].mass_share) for k in "ABC"] == [rom.PAPER_MASS_SHARE] * 3 == [0.5] * 3  # two wheels on one bow
    assert float(c["B"].contact_velocity) == pytest.approx(np.sqrt(2 * G * 0.46))


def test_energy_balance_closes(batch):
    res, _ = batch
    for i, name in enumerate("ABC"):
        r = index_result(res, i)
        assert bool(r.succeeded)
        err = float(r.peaks["energy_balance_error"])  # max over time / (M g (h + stroke))
        assert err < 0.01, (name, err)
        assert err < 1e-4  # the trapezoidal work integrals close far better than required
        diss = float(r.peaks["energy_dissipated"])
        assert 0 < diss < float(r.peaks["energy_initial"])
        assert float(r.t[0]) == 0.0 and float(r.mass_velocity[0]) == pytest.approx(-float(r.contact_velocity))
        assert np.all(np.asarray(r.tire_normal_force) >= 0)
        assert float(r.peaks["stroke"]) > float(r.peaks["deflection"]) > 0
    # Higher drop, heavier mass: larger peak force; the pitched case C loads the gear less per N.
    assert float(res.peak_tire_force[1]) > 1.3 * float(res.peak_tire_force[0])


def test_energy_conserved_without_damping(batch):
    r = index_result(batch[0], 3)
    e = r.energy
    assert float(jnp.max(jnp.abs(e["damping_dissipated"]))) == 0.0
    drift = float(jnp.max(jnp.abs(e["total"] - e["total"][0])) / e["total"][0])
    assert drift < 1e-4, drift


def test_linear_rigid_gear_matches_closed_form_impact(batch):
    r = index_result(batch[0], 4)
    m_tot = 0.5 * 131.0 + 6.0 + 1.5  # the leg's half of case B's mass (PAPER_MASS_SHARE) + synthetic gear mass + wheel
    ref = closed_form_peak(m_tot, 75000.0, 175.0, G, np.sqrt(2 * G * 0.46))
    assert float(r.peak_tire_force) == pytest.approx(ref, rel=2e-4)
    assert float(r.peaks["deflection"]) == 0.0


def test_failed_case_is_flagged_and_the_batch_finishes(batch):
    res, msgs = batch
    ok = np.asarray(res.result == rom._drop.itg.RESULTS.successful)
    assert ok.tolist() == [True] * 5 + [False]
    assert int(res.first_failure[5]) >= 0 and np.all(np.asarray(res.first_failure[:5]) == -1)
    assert any("1 of 6 drop case(s) failed" in m for m in msgs)


def test_validity_guard_warns_beyond_the_static_test(model, batch):
    with pytest.warns(UserWarning, match="wheel:z"):
        msgs = rom.check_drop_validity(model, index_result(batch[0], 1))
    assert msgs
    # the rigid linear gear (case 4: no wheel shapes, no participation) never leaves q = 0, inside the range
    rigid = index_result(batch[0], 4)
    assert np.max(np.abs(np.asarray(rigid.q))) == 0.0
    assert rom.check_drop_validity(model, rigid, warn=False) == []


def _jacobian_and_autodiff(rig, case, y, q, v):
    """The step's closed-form Jacobian, jacfwd of its residual and the engine's default (forward-mode
    columns), at a state in contact (Z = -5 cm)."""
    @jax.jit
    def both(y, q, v):
        term = drop_term(rig, case, FAST)
        coeffs = itg.CoupledCacciolaMuscolino().init(term, FAST.dt, 0)
        start, _, _ = _touchdown(term, rig, case, FAST, ())
        start = eqx.tree_at(lambda s: (s.z, s.q, s.v), start, (jnp.asarray([-0.05]), q, v))
        jac = term.residual_and_jacobian(0.0, y, start, coeffs, None)[1]
        ref = jax.jacfwd(lambda yy: term.residual(0.0, coeffs.predict(start, yy), coeffs, None))(y)
        default = itg.AbstractCoupledTerm.residual_and_jacobian(term, 0.0, y, start, coeffs, None)[1]
        return jac, ref, default

    return both(y, q, v)


def test_closed_form_jacobian_matches_autodiff(model):
    base = rom.DropRig.from_model(model)
    rng = np.random.default_rng(0)
    # general (non-conservative) quadratic and cubic terms: every cross term of the Jacobian
    rig = rom.DropRig(base.omega, base.zeta, jnp.asarray(rng.standard_normal((4, 10)) * 1e7),
                      jnp.asarray(rng.standard_normal((4, 20)) * 1e9), base.wheel_shapes, base.rotation_shapes,
                      base.participation, base.gear_mass, base.tire)
    case = rom.DropCase(125.0, 0.3, 12.0, forward_speed=2.0)

    jac, ref, default = _jacobian_and_autodiff(rig, case, jnp.asarray(rng.normal(size=5) * 10),
                                               jnp.asarray(rng.normal(size=4) * 0.02),
                                               jnp.asarray(rng.normal(size=4) * 0.3))
    np.testing.assert_allclose(jac, ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(default, ref, rtol=1e-12, atol=1e-12)


def test_bad_input_is_rejected(model, tmp_path):
    with pytest.raises(ValueError, match="mass"):
        rom.DropCase(-1.0, 0.3)
    with pytest.raises(ValueError, match="height"):
        rom.DropCase(100.0, -0.1)
    with pytest.raises(ValueError, match="attitude"):
        rom.DropCase(100.0, 0.3, 50.0)
    with pytest.raises(ValueError, match="attitude"):
        rom.DropCase(100.0, 0.3, -45.5)
    no_wheel = rom.ModalROM(model.omega, model.zeta, model.phi, ("s01:z", "wheel:y"))
    with pytest.raises(ValueError, match="wheel:z"):
        rom.DropRig.from_model(no_wheel)
    csv = tmp_path / "cases.csv"
    csv.write_text("name,mass_kg,height_m,speed\nX,100,0.2,3\n")
    with pytest.raises(ValueError, match="unknown column"):
        rom.read_cases(csv)
    csv.write_text("name,mass_kg,height_m,attitude_deg\nX,100,0.2,3\nY,110,0.3,-5\n")
    cases = rom.read_cases(csv)
    assert [c.name for c in cases] == ["X", "Y"] and float(cases[1].attitude_deg) == -5.0
    with pytest.raises(ValueError, match="unknown drop case"):
        rom.drop_test(model, "D")


def test_batch_native_run_equals_single_cases(model):
    """Leading case axes on any rig/case leaf run as one batch (cases on the last axis inside):
    the same numbers as single runs, for a batched case with a shared rig and vice versa."""
    rig = rom.DropRig.from_model(model)
    short = rom.DropSettings(duration=0.05, dt=2e-4, save_every=5)
    cases = rom.stack_cases([rom.PAPER_DROP_CASES[k] for k in "ABC"])
    stiff = [1.0, 1.2, 0.8]
    rigs = jax.tree.map(lambda *xs: jnp.stack(xs), *[
        eqx.tree_at(lambda r: r.tire.vertical_stiffness, rig, rig.tire.vertical_stiffness * s) for s in stiff])
    peaks = jax.jit(lambda r, c: rom.drop_peak_outputs(r, c, short))
    by_case = peaks(rig, cases)
    by_rig = peaks(rigs, rom.PAPER_DROP_CASES["B"])
    for i, k in enumerate("ABC"):
        one = peaks(rig, rom.PAPER_DROP_CASES[k])
        other = peaks(jax.tree.map(lambda x: x[i], rigs), rom.PAPER_DROP_CASES["B"])
        for name in ("peak_tire_force_n", "peak_acceleration_g", "max_deflection_m", "energy_balance_error"):
            assert float(by_case[name][i]) == pytest.approx(float(one[name]), rel=1e-12, abs=1e-15)
            assert float(by_rig[name][i]) == pytest.approx(float(other[name]), rel=1e-12, abs=1e-15)
    # drop_test's histories of one rig and a batch of cases: tests/test_drop_mass_share.py, on the batched run it
    # already makes (one drop compile fewer here)


def test_drop_progress_bar_reports_the_save_blocks(model, capfd):
    res = rom.drop_test(rom.DropRig.from_model(model), [rom.PAPER_DROP_CASES["B"]],
                        settings=rom.DropSettings(duration=0.01, dt=1e-4, save_every=5, progress=True))
    jax.effects_barrier()
    err = capfd.readouterr().err
    assert "20/20" in err and "sample" in err, err[-500:]
    assert bool(np.all(np.asarray(res.succeeded))) and float(np.max(res.tire_normal_force)) > 0


def test_scheme_is_second_order_from_touchdown(model):
    """The tire's damper acts from the instant of touchdown (right-limit force): the coupled scheme
    keeps its second order (starting from F_n(0) = 0 made the peaks first order in dt)."""
    rig = rom.DropRig.from_model(model)
    case = rom.DropCase(136.0, 0.46, 12.0, name="C")  # Table 4 case C with the whole mass on the leg

    def peak(dt, solver="cacciola-muscolino"):
        s = rom.DropSettings(duration=0.1, dt=dt, save_every=1, rtol=1e-12, solver=solver)
        return float(jax.jit(lambda r, c: rom.drop_peak_outputs(r, c, s))(rig, case)["peak_tire_force_n"])

    # Each dt is a compile (settings are static, ~7 s each, the runs take milliseconds), so the order comes from
    # three step sizes by Richardson's ratio of successive differences, without a fine reference solution:
    # 1.89 (the reference-based errors of the same three steps gave 1.92 and 2.00 against dt = 2.5e-5).
    p1, p2, p3 = (peak(dt) for dt in (8e-4, 4e-4, 2e-4))
    order = np.log2(abs(p1 - p2) / abs(p2 - p3))
    assert order > 1.7, ((p1, p2, p3), order)
    # The explicit coupled step (order 4) at the same 2e-4 s lands on this run's Richardson limit: measured
    # 1.5e-4 N from it (2e-8 relative; CM's own error there is 3.0e-3 N); a consistency check between our solvers
    extrapolated = p3 + (p3 - p2) / (2.0**2 - 1.0)
    assert abs(peak(2e-4, "etdrk4") - extrapolated) < 0.05 * abs(p2 - p3)


def test_extra_force_laws_enter_the_drop(model, batch):
    """A bump stop (and any other rom.ExtraForce law) acts on the drop's modal equations: its closed-form
    Jacobian matches autodiff, it limits the deflection, and without damping the energy (its stored work
    included) is conserved."""
    gap = 0.06
    bump = rom.ExtraForce("bilinear_stiffness", "wheel:z", gap=gap, k_contact=2.0e5)
    damper = rom.ExtraForce("viscous_damping", "wheel:y", c=300.0)
    rig = rom.DropRig.from_model(rom.AugmentedROM(model, [rom.ExtraForce("bilinear_stiffness", "wheel:z", gap=gap,
                                                                         k_contact=2.0e5, smoothing=1e-3)]),
                                 extra_forces=[damper])
    case = rom.DropCase(131.0, 0.46, 5.0)
    rng = np.random.default_rng(2)

    jac, ref, _ = _jacobian_and_autodiff(rig, case, jnp.asarray(rng.normal(size=5) * 10),
                                         jnp.asarray([0.5, 0.01, -0.02, 0.01]), jnp.asarray(rng.normal(size=4) * 0.3))
    np.testing.assert_allclose(jac, ref, rtol=1e-10, atol=1e-12)

    # case B undamped without the stop is the module's batched run (case 3): one drop compile fewer
    free = index_result(batch[0], 3)
    stopped = rom.drop_test(_undamped(rom.DropRig.from_model(model, extra_forces=[bump])), "B", settings=FAST,
                            check=False)["B"]
    assert float(free.max_deflection) > gap + 0.02  # the stop engages
    assert float(stopped.max_deflection) < float(free.max_deflection) - 0.01
    e = stopped.energy
    assert float(jnp.max(e["extra_absorbed"])) > 1.0  # J stored in the stop at its peak
    drift = float(jnp.max(jnp.abs(e["total"] - e["total"][0])) / e["total"][0])
    assert drift < 1e-4, drift
