"""Slow drop tests (run with -m slow): gradients vs finite differences, batching vs single runs, CS-23 rule,
full paper cases at the default step, and the full-order article comparison."""

import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _drop_closed_form import closed_form_peak  # noqa: E402

import rom

# One short setting for most tests (each distinct setting compiles once).
FAST = rom.DropSettings(duration=0.2, dt=1e-4, save_every=5)


@pytest.fixture(scope="module")
def model():
    return rom.synthetic_gear_rom()


@pytest.fixture(scope="module")
def rig(model):
    return rom.DropRig.from_model(model)


peak_fn = jax.jit(lambda rig, case: rom.drop_peak_outputs(rig, case, FAST))



@pytest.mark.slow
def test_gradients_match_central_differences(rig):
    """d(peak)/d(omega_1, b_111, K, C, mass, height), exact and smooth peaks, vs central differences."""
    case0 = rom.PAPER_DROP_CASES["A"]
    p0 = {"omega1": rig.omega[0], "b111": rig.cubic[0, 0], "K": rig.tire.vertical_stiffness,
          "C": rig.tire.vertical_damping, "mass": case0.mass, "height": case0.height}

    def outputs(p):
        r = eqx.tree_at(lambda r: (r.omega, r.cubic, r.tire.vertical_stiffness, r.tire.vertical_damping), rig,
                        (rig.omega.at[0].set(p["omega1"]), rig.cubic.at[0, 0].set(p["b111"]), p["K"], p["C"]))
        c = rom.DropCase(p["mass"], p["height"], 0.0)
        o = rom.drop_peak_outputs(r, c, FAST)
        return jnp.stack([o["peak_tire_force_n"], o["peak_tire_force_n_smooth"], o["peak_acceleration_g"],
                          o["max_deflection_m_smooth"]])

    jac = jax.jit(jax.jacrev(outputs))(p0)
    f = jax.jit(outputs)
    for name, x in p0.items():
        h = 1e-6 * abs(float(x))
        fd = (f({**p0, name: x + h}) - f({**p0, name: x - h})) / (2 * h)
        np.testing.assert_allclose(np.asarray(jac[name]), np.asarray(fd), rtol=1e-4, atol=1e-9 * 0 + 1e-12,
                                   err_msg=name)

@pytest.mark.slow
def test_batched_cases_and_parameter_samples_in_one_call(rig):
    cases = rom.stack_cases([rom.PAPER_DROP_CASES[k] for k in "ABC"])
    scale = jnp.array([1.0, 0.95, 1.05])
    rigs = eqx.tree_at(lambda r: r.omega, jax.tree.map(lambda x: jnp.stack([x] * 3), rig),
                       rig.omega[None, :] * scale[:, None])
    batched = jax.jit(jax.vmap(lambda r, c: rom.drop_peak_outputs(r, c, FAST)))(rigs, cases)
    for i, k in enumerate("ABC"):
        r_i = eqx.tree_at(lambda r: r.omega, rig, rig.omega * scale[i])
        single = peak_fn(r_i, rom.PAPER_DROP_CASES[k])
        assert float(batched["peak_tire_force_n"][i]) == pytest.approx(float(single["peak_tire_force_n"]),
                                                                        rel=1e-12)

@pytest.mark.slow
def test_failed_contact_solve_is_flagged_and_the_batch_finishes(model):
    # A strongly softening cubic: the gear has no stiffness left at drop loads.
    soft = rom.ModalROM.from_potential(model.omega, model.zeta, model.phi, model.dofs, None,
                                       np.r_[-2e6, np.zeros(34)], meta=model.meta)
    rig_soft = rom.DropRig.from_model(soft)
    rig_ok = rom.DropRig.from_model(model)
    rigs = jax.tree.map(lambda a, b: jnp.stack([a, b]), rig_ok, rig_soft)
    cases = rom.stack_cases([rom.PAPER_DROP_CASES["B"]] * 2)
    with pytest.warns(RuntimeWarning, match="failed"):
        res = rom.drop_test(rigs, [rom.PAPER_DROP_CASES["B"]] * 2, settings=FAST)
    ok = np.asarray(res.result == rom._drop.itg.RESULTS.successful)
    assert ok.tolist() == [True, False]
    assert int(res.first_failure[1]) >= 0 and int(res.first_failure[0]) == -1
    assert np.isfinite(float(res.peak_tire_force[0]))
    with pytest.raises(RuntimeError, match="failed"):
        rom.drop_test(rig_soft, [rom.PAPER_DROP_CASES["B"]], settings=FAST, throw=True)
    del cases

@pytest.mark.slow
def test_effective_mass_rule_and_lift(rig):
    case = rom.DropCase(131.0, 0.46, 0.0, lift_factor=2 / 3)
    plain = peak_fn(rig, rom.PAPER_DROP_CASES["B"])
    lifted = peak_fn(rig, case)
    assert float(lifted["peak_tire_force_n"]) < float(plain["peak_tire_force_n"])
    eff = rom.drop_test(rig, case, settings=rom.DropSettings(duration=0.2, dt=1e-4, save_every=5,
                                                             effective_mass_rule=True), record=False)
    w_e = float(eff.peaks["effective_mass"])
    d = float(eff.peaks["stroke"])
    assert 131.0 * (0.46 + d / 3) / (0.46 + d) == pytest.approx(w_e, rel=0.05)
    assert float(eff.peaks["limit_load_factor"]) > 2 / 3

def _has_article():
    try:
        from rom.articles._landing_gear import landing_gear_article  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.skipif(not _has_article(), reason="virtual article (rom.articles) not available yet")
@pytest.mark.slow
def test_rom_against_full_order_article():
    """ROM (direct static fit over the drop load range on the three in-plane wheel modes, FE modes 1, 4, 7)
    vs the full-order FE article with the same tire and mass (issue 6: peaks within 5 %).

    Measured 2026-12-14 (0.2 s, dt = 1e-4 s): peak acceleration 0.44 / 0.10 / 0.00 %, peak tire force
    0.35 / 0.24 / 0.33 % (A / B / C).  Before (first four FE modes: only two in plane; no wheel moment in
    the static test): 7-10 %.
    """
    from rom._drop_full import article_drop_rom, compare_with_full_order
    from rom.articles._landing_gear import landing_gear_article

    art = landing_gear_article()
    model = article_drop_rom(art)
    assert model.meta["fe_modes"] == [0, 3, 6]
    out = compare_with_full_order(art, model, quick=True)
    for k in "ABC":
        assert out[k]["full_order_succeeded"]
        assert out[k]["peak_acceleration_error_pct"] < 5.0, (k, out[k]["peak_acceleration_error_pct"])
        assert out[k]["peak_tire_force_error_pct"] < 5.0, (k, out[k]["peak_tire_force_error_pct"])
        # measured well inside: guards the ROM quality against regressions
        assert out[k]["peak_acceleration_error_pct"] < 1.5 and out[k]["peak_tire_force_error_pct"] < 1.5
        assert out[k]["max_deflection_error_pct"] < 2.0


def test_drop_range_static_test_design():
    """The drop-range static test spans the drop's wheel loads: upward with inward and outward scrub up to
    the friction limit, a wheel moment (third in-plane direction) and small downward loads."""
    from rom._drop_full import drop_range_static_loads

    loads = drop_range_static_loads(6000.0, 0.8, 50.0, n_amplitudes=6)
    fy, fz, mx = loads.T
    assert fz.max() == pytest.approx(6000.0) and fz.min() == pytest.approx(-1000.0)
    up = fz > 0
    assert np.max(fy[up] / fz[up]) == pytest.approx(0.8) and np.min(fy[up] / fz[up]) == pytest.approx(-0.8)
    assert set(np.unique(np.sign(mx))) == {-1.0, 0.0, 1.0} and np.abs(mx).max() == pytest.approx(50.0)
    # three independent load directions in the plane (so the three in-plane modes are all excited)
    assert np.linalg.matrix_rank(loads / np.abs(loads).max(0)) == 3


@pytest.mark.slow
def test_energy_balance_closes_on_the_three_cases(model):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = rom.drop_test(model)  # A, B, C batched, default 0.5 s
    # The drop loads are several times the static test's: the validity guard says so.
    assert any("validity" in str(w.message) and "wheel:z" in str(w.message) for w in caught)
    for name, r in res.items():
        assert bool(r.succeeded)
        err = float(r.peaks["energy_balance_error"])
        assert err < 0.01, (name, err)
        assert err < 1e-4  # the trapezoidal work integrals close far better than required
        # Something is dissipated (tire damping, scrub, modal damping) and it is < the input.
        diss = float(r.peaks["energy_dissipated"])
        assert 0 < diss < float(r.peaks["energy_initial"]) + 9.80665 * float(r.peaks["stroke"]) * 140
        # Histories: time from touchdown, mass starts at the contact velocity.
        assert float(r.t[0]) == 0.0 and float(r.mass_velocity[0]) == pytest.approx(-float(r.contact_velocity))
        assert np.all(np.asarray(r.tire_normal_force) >= 0)
    # Higher drop, heavier mass: larger peak force.
    assert float(res["B"].peak_tire_force) > 1.3 * float(res["A"].peak_tire_force)

@pytest.mark.slow
def test_energy_conserved_without_damping(model):
    m = rom.ModalROM(model.omega, jnp.zeros(4), model.phi, model.dofs, model.quadratic, model.cubic,
                     meta=model.meta)
    tire = rom.Tire.paper(vertical_damping=0.0, lateral_stiffness_per_deg=0.0)
    res = rom.drop_test(m, "B", tire, settings=FAST, check=False)["B"]
    e = res.energy
    assert float(jnp.max(jnp.abs(e["damping_dissipated"]))) == 0.0
    drift = float(jnp.max(jnp.abs(e["total"] - e["total"][0])) / e["total"][0])
    assert drift < 1e-4, drift

@pytest.mark.slow
def test_linear_rigid_gear_matches_closed_form_impact(model):
    lin = rom.DropRig.from_model(model.linear())
    assert lin.quadratic is None and lin.cubic is None
    # A rigid gear: no motion of the wheel relative to the mass (all modal shapes at the wheel zero).
    rigid = eqx.tree_at(lambda r: (r.wheel_shapes, r.participation), lin,
                        (jnp.zeros_like(lin.wheel_shapes), jnp.zeros_like(lin.participation)))
    case = rom.PAPER_DROP_CASES["B"]
    out = peak_fn(rigid, case)
    m_tot = float(case.carried_mass) + float(rigid.gear_mass) + 1.5  # the leg's half of case B's mass
    ref = closed_form_peak(m_tot, 75000.0, 175.0, 9.80665, np.sqrt(2 * 9.80665 * 0.46))
    assert float(out["peak_tire_force_n"]) == pytest.approx(ref, rel=2e-4)
    # ... and a very stiff linear gear tends to it.
    stiff = eqx.tree_at(lambda r: r.omega, lin, lin.omega * 30.0)
    out_stiff = peak_fn(stiff, case)
    assert float(out_stiff["peak_tire_force_n"]) == pytest.approx(ref, rel=3e-3)
