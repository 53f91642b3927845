"""1-cosine gusts (CS-25.341 form): formula, batched sweep, gradient w.r.t. the wing's cubic stiffness."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rom

WING = rom.aero.standin_wing_rom()


def test_design_gust_velocity_and_shape():
    fg = rom.flight_profile_alleviation(1.0, 0.85, 3000.0)
    assert fg == pytest.approx(0.5 * (1 - 3000 / 76200 + np.sqrt(0.85)))
    u_sl = float(rom.design_gust_velocity(106.68, 0.0, fg))
    assert u_sl == pytest.approx(17.07 * fg)  # H = 350 ft at sea level: U_ref F_g
    u9 = float(rom.design_gust_velocity(9.0, 0.0, fg))
    assert u9 == pytest.approx(17.07 * fg * (9.0 / 106.68) ** (1 / 6))
    # EAS -> TAS at altitude
    u_1000 = float(rom.design_gust_velocity(106.68, 1000.0, fg))
    uref = 17.07 + (13.41 - 17.07) * 1000 / 4572
    assert u_1000 == pytest.approx(uref * fg * np.sqrt(1.225 / float(rom.isa_density(1000.0))))
    g = rom.OneMinusCosineGust(jnp.asarray(10.0), jnp.asarray(30.0), jnp.asarray(12.0))
    x = jnp.array([0.0, 10.0, 25.0, 40.0, 55.0, 70.0, 90.0])
    np.testing.assert_allclose(np.asarray(g.vertical_velocity(x)), [0, 0, 6.0, 12.0, 6.0, 0.0, 0.0], atol=1e-12)


def test_bad_gust_input_is_rejected():
    with pytest.raises(ValueError, match="speeds"):
        rom.gust_cases([9.0], [1.0], [-50.0])
    with pytest.raises(ValueError, match="speed"):
        rom.gust_peak_outputs(WING, rom.GustCase(jnp.asarray(20.0), jnp.asarray(1.0), jnp.asarray(-80.0)))
    from rom.cli import gust

    with pytest.raises(ValueError, match="9..107"):
        gust.check_lengths([5.0, 50.0])
    bad = rom.ModalROM([188.0], [0.02], [[1.0]], ("tip:z",))
    with pytest.raises(ValueError, match="area1:z"):
        rom.gust_peak_outputs(bad, rom.GustCase(jnp.asarray(20.0), jnp.asarray(1.0), jnp.asarray(80.0)))


@pytest.mark.slow
def test_sweep_of_256_cases_in_one_vmap():
    setup = rom.GustSetup(dt=0.02, tail_s=0.3)
    lengths = np.linspace(9.0, 107.0, 8)
    out = rom.gust_sweep(WING, lengths, [0.25, 0.5, 0.75, 1.0], np.linspace(100.0, 135.0, 8), setup)
    assert out["max_root_moment_nm"].shape == (256,)
    assert bool(np.all(out["converged"]))
    assert int(out["max_coupling_iterations"].max()) < 30
    # more gust, more load: monotone in amplitude for every (H, V)
    m = out["max_root_moment_nm"].reshape(8, 4, 8)
    assert np.all(np.diff(m, axis=1) > 0)
    n = out["max_load_factor"].reshape(8, 4, 8)
    assert np.all(n[:, -1, :] > 1.05)


@pytest.mark.slow
def test_gradient_of_peak_root_moment_wrt_cubic_matches_finite_differences():
    setup = dataclasses.replace(rom.GustSetup(dt=0.01, tail_s=0.2), duration_s=0.6)
    case = rom.GustCase(jnp.asarray(15.0), jnp.asarray(1.0), jnp.asarray(110.0))

    def peak(cubic):
        w = eqx.tree_at(lambda m: m.cubic, WING, cubic)
        return rom.gust_peak_outputs(w, case, setup)["max_root_moment_nm"]

    c0 = WING.cubic
    g = jax.jit(jax.grad(peak))(c0)
    f = jax.jit(peak)
    h = 0.01 * float(c0[0, 0])
    fd = (float(f(c0.at[0, 0].add(h))) - float(f(c0.at[0, 0].add(-h)))) / (2 * h)
    assert float(g[0, 0]) != 0.0
    assert float(g[0, 0]) == pytest.approx(fd, rel=1e-3)
    # an off-diagonal coupling coefficient that is zero in the stand-in: still a correct sensitivity
    h = 1e5
    fd = (float(f(c0.at[2, 9].add(h))) - float(f(c0.at[2, 9].add(-h)))) / (2 * h)
    assert float(g[2, 9]) == pytest.approx(fd, rel=1e-3)
