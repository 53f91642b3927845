"""The share of the equivalent mass carried by the modelled leg (DropCase.mass_share, issue 19 point 6)."""

import warnings

import numpy as np
import pytest

import rom

SHORT = rom.DropSettings(duration=0.06, dt=5e-4, save_every=4)
G = 9.80665


@pytest.fixture(scope="module")
def drops():
    """One batched run: case B with the paper's half share, B with half the mass and share 1, and B whole."""
    b = rom.PAPER_DROP_CASES["B"]
    cases = [b, rom.DropCase(0.5 * float(b.mass), b.height, name="half"), rom.DropCase(b.mass, b.height, name="whole")]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return rom.drop_test(rom.synthetic_gear_rom(), cases, settings=SHORT, check=False)


def test_share_is_the_same_drop_as_the_carried_mass(drops):
    # s M on the leg is, by construction, the drop of a mass s M: every peak agrees to round-off
    for key in ("tire_force", "acceleration", "deflection", "stroke", "load_factor"):
        np.testing.assert_allclose(float(drops.peaks[key][0]), float(drops.peaks[key][1]), rtol=1e-10, atol=0)
    # and it is not the whole mass: half the mass gives a smaller peak force, a larger deceleration
    assert float(drops.peak_tire_force[2]) > 1.1 * float(drops.peak_tire_force[0])
    assert float(drops.peak_acceleration_g[0]) > float(drops.peak_acceleration_g[2])


def test_shared_rig_with_a_list_of_cases_keeps_the_case_axis(drops):
    # one gear, three cases: the histories carry the case axis first (cases x saves [x modes])
    assert drops.mass_displacement.shape == (3, SHORT.n_saves + 1) and drops.q.shape == (3, SHORT.n_saves + 1, 4)


def test_accelerometer_reads_kinematic_plus_one_g(drops):
    acc = np.asarray(drops.accelerometer_g)
    np.testing.assert_allclose(acc, np.asarray(drops.mass_acceleration) / G + 1.0, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(drops.peak_accelerometer_g), np.asarray(drops.peak_acceleration_g) + 1.0,
                               rtol=1e-12)
    s = rom._drop.drop_summary(rom._drop.index_result(drops, 0), rom.PAPER_DROP_CASES["B"], histories=True)
    assert s["case"]["mass_share"] == 0.5 and len(s["histories"]["accelerometer_g"]) == len(s["histories"]["t"])


def test_case_files_old_and_new(tmp_path):
    old = tmp_path / "old.csv"
    old.write_text("name,mass_kg,height_m,attitude_deg\nX,100,0.2,3\n")
    (x,) = rom.read_cases(old)
    assert float(x.mass_share) == 1.0 and float(x.carried_mass) == 100.0  # the earlier format: the whole mass
    new = tmp_path / "new.csv"
    new.write_text("name,mass_kg,height_m,attitude_deg,mass_share\nA,120,0.136,0,0.5\n")
    (a,) = rom.read_cases(new)
    assert float(a.carried_mass) == 60.0 and a.to_dict()["mass_share"] == 0.5
    bad = tmp_path / "bad.csv"
    bad.write_text("name,mass_kg,height_m,mass_share\nA,120,0.136,1.5\n")
    with pytest.raises(ValueError, match="mass_share"):
        rom.read_cases(bad)
    stacked = rom.stack_cases([a, x])
    np.testing.assert_array_equal(np.asarray(stacked.mass_share), [0.5, 1.0])
