"""The sweep perturbs physical quantities (issue 19 point 7): a common stiffness factor on omega^2, a and b,
and failed cases never leave a tail statistic silently (rerun, then a bound with the failed share)."""

import warnings

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import identification
import rom
from rom import sweep
from rom._drop import scale_stiffness


def test_stiffness_factor_scales_the_static_response_as_the_closed_form_says():
    """k (omega^2 q + a q^2 + b q^3) = phi^T F  =>  q_k(F) = q_1(F / k): the stiffened gear at load F sits where
    the nominal one sits at F / k, on a load path that reaches well into the nonlinear range."""
    model = rom.synthetic_gear_rom()
    loads = np.linspace(-1.0, 1.0, 9)[:, None] * np.array([[6000.0, 800.0]])  # wheel:z, wheel:y
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for k in (0.7, 1.3):
            q_k = np.asarray(identification.solve_static(scale_stiffness(model, k), loads))
            q_1 = np.asarray(identification.solve_static(model, loads / k))
            np.testing.assert_allclose(q_k, q_1, rtol=1e-9, atol=1e-12 * np.abs(q_1).max())
        # the response is nonlinear there (so omega alone would not give the same scaling)
        lin = np.asarray(identification.solve_static(model.linear(), loads))
        q = np.asarray(identification.solve_static(model, loads))
    assert np.max(np.abs(q - lin)) > 0.05 * np.max(np.abs(lin))
    omega_only = rom.ModalROM(np.sqrt(1.3) * np.asarray(model.omega), model.zeta, model.phi, model.dofs,
                              model.quadratic, model.cubic)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        q_w = np.asarray(identification.solve_static(omega_only, loads))
        q_k = np.asarray(identification.solve_static(scale_stiffness(model, 1.3), loads))
    assert np.max(np.abs(q_w - q_k)) > 1e-3 * np.max(np.abs(q_k))  # perturbing omega alone is another model


def test_stiffness_factor_on_a_batched_rig():
    rig = rom.DropRig.from_model(rom.synthetic_gear_rom())
    k = jnp.asarray([0.9, 1.0, 1.21])
    stack = lambda x: jnp.stack([x] * 3)  # noqa: E731 - three cases on a leading axis
    assert rig.quadratic is None  # the synthetic gear is cubic only (None stays None)
    batched = eqx.tree_at(lambda r: (r.omega, r.cubic), rig, (stack(rig.omega), stack(rig.cubic)))
    batched = scale_stiffness(batched, k)
    np.testing.assert_allclose(np.asarray(batched.omega[2]), 1.1 * np.asarray(rig.omega), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(batched.cubic[0]), 0.9 * np.asarray(rig.cubic), rtol=1e-14)
    assert batched.quadratic is None
    np.testing.assert_array_equal(np.asarray(batched.omega[1]), np.asarray(rig.omega))  # k = 1 changes nothing
    same = scale_stiffness(rom.synthetic_gear_rom(), 1.21)
    np.testing.assert_allclose(np.asarray(rom.DropRig.from_model(same).omega), np.asarray(batched.omega[2]),
                               rtol=1e-14)
    with pytest.raises(ValueError, match="stiffness factor"):
        scale_stiffness(rig, -1.0)


def test_percentile_bounds_bracket_every_fill_of_the_failed_cases():
    rng = np.random.default_rng(4)
    full = rng.lognormal(size=2000)
    for n_failed in (0, 5, 15):
        miss = rng.choice(full.size, n_failed, replace=False)
        known = np.delete(full, miss)
        b = sweep.percentile_bounds(known, n_failed, 99.0)
        assert b["is_bound"] == (n_failed > 0) and b["failed_share"] == n_failed / full.size
        assert b["low"] <= np.percentile(full, 99.0) <= b["high"]  # the true p99, whatever the failed ones were
        for fill in (-1e9, 1e9, 0.5):  # the extreme fills reach the bounds, any other lies inside
            with_fill = np.percentile(np.concatenate([known, np.full(n_failed, fill)]), 99.0)
            assert b["low"] - 1e-12 <= with_fill <= b["high"] + 1e-12
        if n_failed == 0:
            assert b["low"] == b["high"] == b["value"] == np.percentile(full, 99.0)
        if n_failed == 5:  # 0.25 % failed, below the 1 % tail: a finite bound
            assert np.isfinite(b["high"]) and b["high"] > b["value"]
    # more failed than the tail holds: the p99 is not known at all from above
    assert sweep.percentile_bounds(rng.normal(size=980), 20, 99.0)["high"] == np.inf


def _scenario(fail_above):
    """SYNTHETIC: y = 3 x^2 (closed form); flags the cases with x > fail_above as failed (y = NaN there)."""
    def fn(params):
        x = params["x"]
        bad = x > fail_above
        return {"y": jnp.where(bad, jnp.nan, 3.0 * x**2), "failed": bad}
    return fn


def test_failed_cases_are_rerun_and_what_still_fails_makes_a_bound():
    base = {"x": jnp.asarray(1.0)}
    dists = {"x": sweep.Normal(std=0.5)}
    res = sweep.run_sweep(_scenario(1.6), base, dists, 400, ["y"], chunk_size=400, progress=False, seed=1)
    assert 20 < res.n_failed < 80  # P(x > 1.6) = 11.5 %
    # the "finer" scenario succeeds up to 2.0: those cases come back with the closed-form value
    again = sweep.rerun_failed(res, _scenario(2.0), base, dists, chunk_size=16)
    x = again.parameters[:, 0]
    info = again.meta["rerun"]
    assert info["cases"] == res.n_failed and info["recovered"] == int(np.sum((x > 1.6) & (x <= 2.0)))
    assert again.n_failed == int(np.sum(x > 2.0)) == info["still_failed"]
    ok = ~again.failed
    np.testing.assert_allclose(again.outputs["y"][ok], 3.0 * x[ok] ** 2, rtol=1e-12)
    assert res.n_failed > again.n_failed  # the input is not changed
    b = sweep.percentile_bounds(again.values("y"), again.n_failed, 99.0)
    assert b["is_bound"] == (again.n_failed > 0)
    assert b["low"] <= np.percentile(3.0 * x**2, 99.0) <= b["high"]  # the truth (every case) lies inside
    with pytest.raises(ValueError, match="columns"):
        sweep.rerun_failed(res, _scenario(2.0), {"x": jnp.asarray(1.0), "z": jnp.asarray(0.0)},
                           {"z": sweep.Normal(std=1.0)})
