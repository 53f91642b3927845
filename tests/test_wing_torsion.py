"""Wing torsion (issue 21 point 1): twist measured from the virtual modal test's leading/trailing-edge sensor pairs,
the strips' angle of attack and pitching moment about the elastic axis, and what it does in flight."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import identification
import rom
import rom.articles
from rom import aero
from rom._aircraft import _level_rb, static_aeroelastic_solution


@pytest.fixture(scope="module")
def article():
    return rom.articles.wing_article()


@pytest.fixture(scope="module")
def flight_linear():
    """Modes 1-4 of the virtual article at the flight DOFs, twist rows from its sensor pairs (no modal-test noise)."""
    return identification.wing_flight_linear()


def test_pair_twist_of_a_rigid_section_rotation():
    # a rigid nose-up rotation theta about the elastic axis moves a point x aft of it by z = z0 - x theta
    theta, z0 = 0.03, 0.01
    x_le, x_te = -0.1, 0.25
    assert aero.pair_twist(z0 - x_le * theta, z0 - x_te * theta, x_le, x_te) == pytest.approx(theta, rel=1e-12)
    with pytest.raises(ValueError, match="x_te must lie aft"):
        aero.pair_twist(0.0, 0.0, 0.2, 0.1)


def test_sensor_pair_twist_matches_the_article_rotations(article):
    """The twist rows measured from the pairs p01..p12 (10 % / 80 % chord) against the article's own nodal rotations
    (its area<i>:ry / tip:ry rows; the stand-in article is the reference, a consistency check): exact at the tip
    (a sensor station), within 0.6 % at the strip centres for the first two torsion modes (cubic spline between the
    stations), zero for the bending modes; the sign is nose-up (leading edge up)."""
    _, _, (le, te) = aero._twist.sensor_pair_layout()
    m = article.modal_rom(8, list(rom.FLIGHT_DOFS) + list(le + te))
    mt = aero.with_sensor_twist(m)
    assert mt.dofs == rom.FLIGHT_DOFS + ("tip:ry",) + aero.TWIST_DOFS and "torsion" in mt.meta
    truth = article.modal_rom(8, list(aero.TWIST_DOFS) + ["tip:ry"])
    tw, tt = np.asarray(mt.phi)[-6:], np.asarray(truth.phi)[:6]
    np.testing.assert_allclose(np.asarray(mt.phi)[mt.dof_index("tip:ry")], np.asarray(truth.phi)[6], rtol=1e-9,
                               atol=1e-9)
    torsion = aero.torsion_modes(mt)
    assert torsion[:2] == [1, 4]  # article modes 2 (93 Hz) and 5 (185 Hz)
    for r in torsion[:2]:
        assert np.linalg.norm(tw[:, r] - tt[:, r]) < 6e-3 * np.linalg.norm(tt[:, r])
    for r in (0, 3):  # flap bending 1, 2: no twist (centre of mass and loads on the elastic axis)
        assert np.max(np.abs(tw[:, r])) < 1e-8 * np.max(np.abs(np.asarray(m.phi)[:, r]))
    # nose-up: in mode 2 the leading-edge sensor moves opposite to (and less than) the trailing-edge one
    phi2 = np.asarray(m.phi)[:, 1]
    z_le, z_te = phi2[m.dof_index("p11:z")], phi2[m.dof_index("p12:z")]
    assert np.sign(tw[-1, 1]) == np.sign(z_le - z_te)
    with pytest.raises(ValueError, match="sensor DOFs"):
        aero.with_sensor_twist(article.modal_rom(2, list(rom.FLIGHT_DOFS)))


def test_flight_rom_twist_and_static_twist_against_the_article(flight_linear, article):
    """identification.wing_torsion_check on the flight ROM (modes 1-4, twist from the sensor pairs): its torsion mode
    is article mode 2 with the twist shape within 0.2 %; its linear static twist under a 10 N m torque spread like a
    uniform pitching moment is the article's FE solution within 2 % at the tip strip (one torsion mode kept)."""
    lin, note = flight_linear
    assert "sensor pairs" in note and lin.n_modes == 4
    chk = identification.wing_torsion_check(lin, article)
    (tm,) = chk["torsion_modes"]
    assert tm["mode"] == 2 and tm["article_mode"] == 2 and tm["frequency_matched"]
    assert tm["twist_rel_error"] < 2e-3 and tm["mac"] > 0.9999
    st = chk["static_twist"]
    assert st["tip_strip_rel_error"] < 0.02 and st["max_error_rel_to_tip_strip"] < 0.05
    assert 0.3 < st["article_twist_deg"][-1] < 0.7  # nose-up under a nose-up torque; ~1200 N m/rad


def _typical_section(k_theta):
    """One twist mode: every strip twists by the same theta = q (a rigid wing on a root torsion spring k_theta)."""
    dofs = ("tip:z",) + aero.LOAD_DOFS + aero.TWIST_DOFS
    phi = np.zeros((len(dofs), 1))
    phi[-6:, 0] = 1.0
    return rom.ModalROM([np.sqrt(k_theta)], [0.02], phi, dofs)


def _linear_tables(cla, alpha0_deg, cm0):
    """CL = cla (alpha - alpha0), CD = 0.01, Cm = cm0 on a grid (exact under multilinear interpolation)."""
    q = np.array([0.0, 100.0, 200.0])
    a = np.array([-30.0, 30.0])
    vals = np.zeros((3, 2, 3))
    vals[:, :, 0] = cla * np.radians(a - alpha0_deg)[None, :]
    vals[:, :, 1] = 0.01
    vals[:, :, 2] = cm0
    return aero.AeroTables(aero.Table((q, a), vals, ("q_psf", "alpha_deg"), ("extrapolate", "clamp")),
                           {"source": "test: linear tables"})


@pytest.mark.parametrize("cm0, alpha_deg, q_over_qd", [(-0.095, -4.0, 0.5), (0.0, -2.0, 0.2), (0.0, -2.0, 0.8),
                                                       (-0.095, 3.0, 0.6)])
def test_static_twist_of_a_typical_section_against_its_closed_form(cm0, alpha_deg, q_over_qd):
    """theta = M0 / (k_theta - q CLa E): M0 = q (Cm0 sum(S_i c_i) + CLa (alpha - alpha0) E), E = sum(L-share_i e c_i)
    with e = (elastic axis - 1/4) chord, the aerodynamic centre ahead of the elastic axis; divergence at
    q_D = k_theta / (CLa E).  The flight system's static aeroelastic solution (strip loads, twist rows, generalized
    force) against it: nose-down under the camber moment alone, amplified by 1 / (1 - q/q_D) under lift."""
    k_theta, cla, alpha0 = 1500.0, 4.6, -4.0
    pf = aero.WingPlanform()
    edges, y = pf.stations()
    c = pf.chord(y)
    e_sum = np.sum(pf.half_area_m2 * pf.schrenk_fractions() * (pf.elastic_axis - 0.25) * c)
    sc = np.sum(c**2 * np.diff(edges))
    q_d = k_theta / (cla * e_sum)
    qbar = q_over_qd * q_d
    speed = np.sqrt(2 * qbar / 1.225)
    fs = rom.flight_system(_typical_section(k_theta), tables=_linear_tables(cla, alpha0, cm0))
    rb = _level_rb(jnp.radians(alpha_deg), speed, 0.0)
    sol = static_aeroelastic_solution(fs, rb, 0.0, 0.0)
    assert bool(sol.converged)
    m0 = qbar * (cm0 * sc + cla * np.radians(alpha_deg - alpha0) * e_sum)
    theta = m0 / (k_theta - qbar * cla * e_sum)
    assert float(sol.q[0]) == pytest.approx(theta, rel=1e-9)
    assert float(fs.tip_twist(sol.q)) == pytest.approx(theta, rel=1e-9)
    if cm0 < 0 and alpha_deg == alpha0:
        assert theta < 0  # the camber moment alone twists nose-down (wash-out)
    if cm0 == 0:
        assert theta / (m0 / k_theta) == pytest.approx(1 / (1 - q_over_qd), rel=1e-9)


def test_strip_divergence_pressure_of_a_typical_section():
    """rom.aero.strip_divergence_pressure against q_D = k_theta / (CLa E) (closed form, as above)."""
    k_theta, cla = 1500.0, 4.6
    pf = aero.WingPlanform()
    _, y = pf.stations()
    e_sum = np.sum(pf.half_area_m2 * pf.schrenk_fractions() * (pf.elastic_axis - 0.25) * pf.chord(y))
    d = aero.strip_divergence_pressure(_typical_section(k_theta), _linear_tables(cla, -4.0, -0.095))
    assert d["converged"] and d["dynamic_pressure_pa"] == pytest.approx(k_theta / (cla * e_sum), rel=1e-9)
    # a section whose elastic axis is at the aerodynamic centre cannot diverge
    d0 = aero.strip_divergence_pressure(_typical_section(k_theta), _linear_tables(cla, -4.0, -0.095),
                                        aero.WingPlanform(elastic_axis=0.25))
    assert d0["dynamic_pressure_pa"] is None


def test_pitching_moment_generalized_force_is_the_virtual_work_derivative(flight_linear):
    """phi^T f of the strip loads (lift at the DOFs' plunge rows, torsion L e c + M_c/4 at the twist rows) is the
    derivative of the virtual work of the frozen loads: each strip's lift acting at its aerodynamic centre
    (quarter chord, e c ahead of the elastic axis: z_ac = z_ea + e c theta) plus the quarter-chord couple times the
    twist; central differences in every modal coordinate."""
    lin, _ = flight_linear
    strip = aero.strip_model(lin)
    assert strip.has_torsion
    tables = aero.naca4415_standin_tables()
    q0 = jnp.array([0.02, 0.003, 0.0, -0.001])
    y0 = lin.displacement(q0)
    sl = aero.strip_loads(strip, tables, jnp.radians(4.0), 4000.0, 80.0, y0, jnp.zeros_like(y0))
    assert float(jnp.sum(sl.pitch_moment)) < 0 and float(jnp.sum(sl.lift)) > 0
    p = np.asarray(lin.modal_load(aero.dof_forces(strip, sl.lift, sl.torsion)))
    ec = strip.ea_offset * strip.chord

    def work(q):
        y = lin.displacement(q)
        z_ac = strip.plunge_rows @ y + ec * (strip.twist_rows @ y)
        return jnp.sum(sl.lift * z_ac) + jnp.sum(sl.pitch_moment * (strip.twist_rows @ y))

    h = 1e-6
    fd = np.array([(work(q0 + h * e) - work(q0 - h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(p, fd, rtol=1e-7, atol=1e-9 * np.max(np.abs(p)))
    assert abs(p[1]) > 1e-3 * np.max(np.abs(p))  # the torsion mode is loaded


def test_flight_with_torsion_washes_out_at_cruise_and_in_at_high_lift(flight_linear):
    """Trim with the flight ROM's twist rows against the same ROM with them zeroed.  At 100 m/s (CL ~ 0.2) the
    quarter-chord camber moment (Cm -0.095) outweighs the lift's moment about the elastic axis (CL x 0.10): the
    wing twists nose-down, loses lift outboard, trims at a higher angle of attack and bends less.  At 40 m/s
    (CL ~ 1.1) the lift's moment wins: a small nose-up twist (wash-in).  The sign of the twist is the sign of the
    strips' torque at the untwisted trim."""
    lin, _ = flight_linear
    phi = np.asarray(lin.phi).copy()
    phi[[lin.dof_index(d) for d in ("tip:ry",) + aero.TWIST_DOFS]] = 0.0
    flat = rom.ModalROM(lin.omega, lin.zeta, phi, lin.dofs, meta=lin.meta)
    results = {}
    for name, wing in (("twist", lin), ("flat", flat)):
        fs = rom.flight_system(wing)
        for v in (100.0, 40.0):
            tr = rom.trim(fs, v, 500.0)
            assert bool(tr.converged)
            results[name, v] = (float(tr.alpha), float(fs.tip_deflection(tr.qw)), float(fs.tip_twist(tr.qw)), tr, fs)
    a_t, tip_t, tw_t, _, _ = results["twist", 100.0]
    a_f, tip_f, tw_f, tr_f, fs_f = results["flat", 100.0]
    assert tw_f == 0.0 and np.degrees(tw_t) < -1.0
    assert a_t > a_f + np.radians(0.5) and tip_t < 0.7 * tip_f
    sl = aero.strip_loads(fs_f.strip, fs_f.tables, tr_f.alpha, tr_f.loads.qbar, tr_f.loads.airspeed,
                          flat.displacement(tr_f.qw), jnp.zeros(flat.n_dofs))
    assert float(jnp.sum(sl.torsion)) < 0
    a_t, tip_t, tw_t, _, _ = results["twist", 40.0]
    a_f, tip_f, _, _, _ = results["flat", 40.0]
    assert 0.0 < np.degrees(tw_t) < 1.0 and a_t < a_f
    jax.clear_caches()
