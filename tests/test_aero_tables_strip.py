"""Stand-in NACA 4415 tables, strip loads and the stand-in wing ROM."""

import jax.numpy as jnp
import numpy as np
import pytest

import rom
from rom.aero import PSF_PA, naca4415_standin_tables, standin_wing_rom, static_test_loads, strip_loads, strip_model

TABLES = naca4415_standin_tables()
WING = standin_wing_rom()


def test_tables_are_labelled_stand_in_and_on_the_seed_grid():
    assert TABLES.meta["source"] == "stand-in"
    np.testing.assert_array_equal(np.asarray(TABLES.table.axes[0]), np.arange(0.0, 201.0, 25.0))
    assert TABLES.table.names == ("q_psf", "alpha_deg")
    assert TABLES.table.values.shape[-1] == 3


def test_lift_line_zero_lift_angle_and_finite_wing_slope():
    q = 100 * PSF_PA
    cl0, _, _ = TABLES.coefficients(q, -4.0)
    assert abs(float(cl0)) < 1e-3  # section zero-lift angle survives the lifting-line correction (stall blend ~1e-4)
    cl_a, _, _ = TABLES.coefficients(q, 2.0)
    cl_b, _, _ = TABLES.coefficients(q, 4.0)
    slope = float(cl_b - cl_a) / np.radians(2.0)
    a0, ar, e = rom.aero._tables.SECTION_LIFT_SLOPE, TABLES.meta["aspect_ratio"], rom.aero._tables.PLANFORM_E
    assert slope == pytest.approx(a0 / (1 + a0 / (np.pi * ar * e)), rel=2e-3)


def test_stall_and_reynolds_dependence():
    alpha = np.asarray(TABLES.table.axes[1])
    cl = np.asarray(TABLES.table.values[..., 0])
    cd = np.asarray(TABLES.table.values[..., 1])
    clmax = cl.max(axis=1)
    assert np.all(np.diff(clmax) >= -1e-12) and clmax[-1] > clmax[0]  # higher Re, higher CLmax
    k = np.argmax(cl[-1])
    assert 10.0 < alpha[k] < 20.0 and cl[-1, -1] < clmax[-1] - 0.3  # lift breaks down after stall
    assert cd[-1, 12] < cd[1, 12]  # profile drag falls with Reynolds number (alpha = 0)


def test_table_edges_raise_under_the_error_policy():
    strict = TABLES.with_edge("error")
    with pytest.raises(ValueError, match="alpha_deg"):
        strict.coefficients(50 * PSF_PA, 30.0)
    with pytest.raises(ValueError, match="q_psf"):
        strict.coefficients(250 * PSF_PA, 2.0)
    with pytest.raises(ValueError, match="q_psf"):
        strict.coefficients(-1.0, 2.0)
    # the default clamps dynamic pressure (150 m/s leg) but not the angle of attack
    c_hi = TABLES.coefficients(280 * PSF_PA, 2.0)
    c_edge = TABLES.coefficients(200 * PSF_PA, 2.0)
    np.testing.assert_allclose(np.asarray(c_hi), np.asarray(c_edge))


def test_rigid_strips_add_up_to_the_table():
    strip = strip_model(WING)
    assert float(jnp.sum(strip.lift_fraction)) == pytest.approx(1.0)
    zero = jnp.zeros(WING.n_dofs)
    q = 5000.0
    alpha = np.radians(3.0)
    sl = strip_loads(strip, TABLES, alpha, q, 90.0, zero, zero)
    cl, cd, cm = TABLES.coefficients(q, 3.0)
    assert float(jnp.sum(sl.lift)) == pytest.approx(q * strip.half_area * float(cl), rel=1e-12)
    assert float(jnp.sum(sl.drag)) == pytest.approx(q * strip.half_area * float(cd), rel=1e-12)
    # Schrenk loading: inboard strips carry more than outboard ones
    assert np.all(np.diff(np.asarray(strip.lift_fraction)) < 0)


def test_deformation_changes_the_local_angle_of_attack():
    strip = strip_model(WING)
    y = np.zeros(WING.n_dofs)
    twist = 0.01
    for i in range(6):
        y[WING.dof_index(f"area{i + 1}:ry")] = twist
    zero = jnp.zeros(WING.n_dofs)
    a, _ = rom.aero.local_alpha(strip, 0.02, jnp.asarray(y), zero, 100.0)
    np.testing.assert_allclose(np.asarray(a), 0.02 + twist, atol=1e-15)
    # plunging up at 1 m/s at 100 m/s: -0.01 rad; a linear bending shape gives a uniform slope
    ydot = np.zeros(WING.n_dofs)
    for i in range(6):
        ydot[WING.dof_index(f"area{i + 1}:z")] = 1.0
    a, _ = rom.aero.local_alpha(strip, 0.02, zero, jnp.asarray(ydot), 100.0)
    np.testing.assert_allclose(np.asarray(a), 0.01, atol=1e-15)
    ylin = np.zeros(WING.n_dofs)
    for i, yy in enumerate(np.asarray(strip.y)):
        ylin[WING.dof_index(f"area{i + 1}:z")] = 0.1 * yy
    ylin[WING.dof_index("tip:z")] = 0.1 * 1.5
    a, slope = rom.aero.local_alpha(strip, 0.0, jnp.asarray(ylin), zero, 100.0)
    np.testing.assert_allclose(np.asarray(slope), 0.1, atol=1e-12)
    np.testing.assert_allclose(np.asarray(a), -strip.sin_sweep * 0.1, atol=1e-12)


def test_wing_model_without_load_dofs_is_rejected():
    bad = rom.ModalROM([188.0], [0.02], [[1.0], [2.0]], ("tip:z", "p01:z"))
    with pytest.raises(ValueError, match="area1:z"):
        strip_model(bad)
    with pytest.raises(ValueError, match="load"):
        rom.flight_system(bad)


def test_standin_wing_reproduces_the_static_test_table3():
    d = rom.seed_data("composite_wing")["static_test"]
    loads = np.asarray(d["load_n"], float)
    tip_mm = np.asarray(d["displacement_mm"], float)
    f = static_test_loads(WING, loads)
    got = []
    for row in f:
        q, res = rom.static_deflection(WING, row)
        assert float(res) < 1e-9
        got.append(1e3 * float(WING.displacement(q)[WING.dof_index("tip:z")]))
    got = np.array(got)
    assert np.max(np.abs(got - tip_mm)) < 1.0  # mm, over 4.5 .. 72 mm
    assert WING.meta["source"] == "stand-in"
    f_hz = np.asarray(WING.frequencies_hz)
    np.testing.assert_allclose(f_hz, [30.03, 104.23, 194.89])
