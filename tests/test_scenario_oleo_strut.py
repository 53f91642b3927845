"""A user scenario on the engine: an oleo-pneumatic shock strut between an airframe mass and the gear.

The scenario is written the way a user would (no engine code): the strut law and a term of
``integrators.integrate_coupled`` that holds the drop rig's term (``rom.drop_term``) and adds the
airframe as a second rigid coordinate.  Checked against physics, not against itself: the energy
balance of every run, the locked-strut limit against the plain drop rig (an independent
assembly), batched runs against single runs, the trends of a 3 x 3 sweep of drop heights and
orifice areas (one batched run; a failed case stays in its table, flagged), and ``jax.jacrev``
through the engine's reverse pass (``integrators.DiscreteAdjoint``) of the peak stroke and load
with respect to the orifice area and the charge pressure against central finite differences (and,
slow, against autodiff through the scan).  Last, recordings of strut drops (the airframe's
accelerometer) against the plain rig model, which lacks the strut: the misfit must be far above
the noise, and the diagnosis (slow) must flag it and not claim to explain it.  The gear is the
synthetic stand-in gear ROM.
"""

import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import identification
import integrators as itg
import rom

SETTINGS = rom.DropSettings(duration=0.25, dt=1e-4, save_every=10)
P_ATM = 101_325.0


# ----------------------------------------------------------------------------- the user's scenario
class OleoPneumaticStrut(eqx.Module):
    """Textbook strut law (Milwitzky & Cook, NACA TR 1154, 1953; Currey, *Aircraft Landing Gear Design*, 1988):

    F(x, x') = A [p0 (V0 / (V0 - A x))^n - p_atm] + rho A^3 / (2 (Cd A_o)^2) x' |x'|  +  k_stop min(x, 0)

    x: stroke (m, compression > 0); polytropic gas spring charged to p0 (absolute) in V0 at full extension,
    quadratic orifice damping (hydraulic area = piston area A), a stiff top-out stop that holds the preload
    A (p0 - p_atm) while the strut hangs extended.  Parameters: a light-aircraft nose strut (stated, not measured).
    """

    area: float = 2.0e-3  # m^2, 50 mm piston
    charge_pressure: float = 0.6e6  # Pa absolute
    gas_volume: float = 4.0e-4  # m^3 at full extension (0.2 m of stroke is 1.0 V0)
    polytropic_index: float = 1.1  # dynamic compression (Currey: 1.1 to 1.4)
    oil_density: float = 850.0  # kg/m^3 (MIL-H-5606)
    orifice_area: float = 1.0e-4  # m^2 (11.3 mm)
    discharge_coefficient: float = 0.7
    stop_stiffness: float = 1.0e7  # N/m

    def force(self, x, rate):
        gas = self.area * (self.charge_pressure * (self.gas_volume / (self.gas_volume - self.area * x))
                           ** self.polytropic_index - P_ATM)
        orifice = self.oil_density * self.area**3 / (2.0 * (self.discharge_coefficient * self.orifice_area) ** 2)
        return gas + orifice * rate * jnp.abs(rate) + self.stop_stiffness * jnp.minimum(x, 0.0)


class StrutDrop(itg.AbstractCoupledTerm):
    """z[0]: the airframe mass on the strut; z[1]: the strut's lower tube carrying the gear (the drop rig's mass)."""

    gear: rom.DropTerm
    strut: OleoPneumaticStrut
    airframe_mass: float
    free_stroke: float  # stroke in free fall (the stop holds the preload)

    omega = property(lambda self: self.gear.omega)
    zeta = property(lambda self: self.gear.zeta)
    n_rigid = property(lambda self: 2)

    def update_scale(self, args):
        return self.gear.g

    def stroke(self, s):
        return s.z[1] - s.z[0] + self.free_stroke, s.zd[1] - s.zd[0]

    def residual(self, t, end, coeffs, args):
        f = self.strut.force(*self.stroke(end))
        gear = itg.CoupledState(end.z[1:], end.zd[1:], end.zdd[1:], end.q, end.v, end.n)
        r_gear = self.gear.residual(t, gear, coeffs, args)  # its rigid row is divided by its mass
        r_air = end.zdd[0] + self.gear.g - f / self.airframe_mass
        return jnp.concatenate([r_air[None], r_gear.at[0].add(f / self.gear.m_total)])


def strut_drop(model, strut, airframe_mass, height, *, lower_mass=8.0, settings=SETTINGS, rig=None, adjoint=None):
    """Run the scenario from touchdown; (observed, per-save records, flags).

    ``rig``: the drop rig of the gear (default ``rom.DropRig.from_model(model)``); ``adjoint``: how ``jax.grad``
    differentiates the run (``integrators.DiscreteAdjoint()``: the engine's reverse pass; default: autodiff)."""
    x0 = jnp.zeros(jnp.broadcast_shapes(*(jnp.shape(leaf) for leaf in jax.tree.leaves(strut))))
    for _ in range(30):  # the free-fall stroke: F(x0, 0) = 0 on the stop (Newton, elementwise)
        f, slope = jax.jvp(lambda x: strut.force(x, 0.0), (x0,), (jnp.ones_like(x0),))
        x0 = x0 - f / slope
    rig = rom.DropRig.from_model(model) if rig is None else rig
    gear = rom.drop_term(rig, rom.DropCase(lower_mass, height), settings)
    term = StrutDrop(gear, strut, airframe_mass, x0)
    batch = jnp.shape(gear.m_total)
    v0 = jnp.broadcast_to(-jnp.sqrt(2.0 * gear.g * height), batch)
    zero_q = jnp.zeros(gear.w_z.shape)
    start = itg.CoupledState(jnp.zeros((2,) + batch), jnp.stack([v0, v0]), jnp.zeros((2,) + batch), zero_q, zero_q,
                             zero_q)
    start, start_residual = itg.consistent_state(term, start, dt=settings.dt)

    def energy(s):
        """Kinetic + gravity + gas/stop potential + modal strain (the polynomial's work is in ``observed``)."""
        x, _ = term.stroke(s)
        z_a, zd_a, z_b, zd_b = s.z[0], s.zd[0], s.z[1], s.zd[1]
        kinetic = 0.5 * airframe_mass * zd_a**2 + gear.kinetic_energy(zd_b, s.v)
        gravity = gear.g * (airframe_mass * z_a + gear.m_total * z_b + jnp.sum(gear.coupling * s.q, 0))
        n = strut.polytropic_index
        gas = (strut.charge_pressure * strut.gas_volume**n / (n - 1.0)
               * ((strut.gas_volume - strut.area * x) ** (1.0 - n) - (strut.gas_volume - strut.area * x0) ** (1.0 - n))
               - P_ATM * strut.area * (x - x0))
        stop = 0.5 * strut.stop_stiffness * (jnp.minimum(x, 0.0) ** 2 - jnp.minimum(x0, 0.0) ** 2)
        strain = 0.5 * jnp.sum(gear.omega**2 * s.q**2, 0)
        return kinetic + gravity + gas + stop + strain

    c_modal = 2 * gear.zeta * gear.omega
    orifice = strut.oil_density * strut.area**3 / (2.0 * (strut.discharge_coefficient * strut.orifice_area) ** 2)

    def observe(obs, s0, s1):
        """Work absorbed by the tire (normal and lateral), the orifice, modal damping and the polynomial stiffness (trapezoid rule)."""
        tau0, fn0, fl0 = gear.contact(s0.z[1], s0.zd[1], s0.q, s0.v)
        tau1, fn1, fl1 = gear.contact(s1.z[1], s1.zd[1], s1.q, s1.v)
        r0, r1 = term.stroke(s0)[1], term.stroke(s1)[1]
        g0, g1 = gear.restoring_force(s0.q), gear.restoring_force(s1.q)
        dt = settings.dt
        absorbed = (0.5 * (fn0 + fn1) * (tau1 - tau0) - 0.5 * (fl0 + fl1) * jnp.sum(gear.w_y * (s1.q - s0.q), 0)
                    + 0.5 * dt * orifice * (jnp.abs(r0) ** 3 + jnp.abs(r1) ** 3)
                    + 0.5 * dt * jnp.sum(c_modal * (s0.v**2 + s1.v**2), 0) + 0.5 * jnp.sum((g0 + g1) * (s1.q - s0.q), 0))
        return {"absorbed": obs["absorbed"] + absorbed, "stroke": jnp.maximum(obs["stroke"], term.stroke(s1)[0]),
                "tire": jnp.maximum(obs["tire"], fn1), "strut": jnp.maximum(obs["strut"], strut.force(*term.stroke(s1))),
                "airframe_acc": jnp.maximum(obs["airframe_acc"], s1.zdd[0])}

    def record(s, obs):
        return {"balance": energy(s) + obs["absorbed"], "stroke": term.stroke(s)[0], "airframe_acc": s.zdd[0],
                "tire": gear.contact(s.z[1], s.zd[1], s.q, s.v)[1]}

    zero = jnp.zeros(batch)
    obs0 = {"absorbed": zero, "stroke": zero + x0, "tire": zero, "strut": strut.force(*term.stroke(start)),
            "airframe_acc": start.zdd[0]}
    solver = itg.CoupledCacciolaMuscolino(rtol=settings.rtol, max_iterations=settings.max_iterations)
    _, obs, rec, flags = itg.integrate_coupled(term, solver, state0=start, dt=settings.dt, n_saves=settings.n_saves,
                                               save_every=settings.save_every, observe=observe, observed0=obs0,
                                               record=record, adjoint=adjoint)
    rec["balance0"], rec["start_residual"] = energy(start), start_residual
    rec["start"] = start
    return obs, rec, flags


# ----------------------------------------------------------------------------- checks
@pytest.fixture(scope="module")
def model():
    return rom.synthetic_gear_rom()


HEIGHTS, AREAS = (0.2, 0.3, 0.4), (0.7e-4, 1.0e-4, 1.4e-4)  # the sweep: drop heights (m) x orifice areas (m^2)
# the finite-difference neighbours of the nominal strut at 0.3 m: orifice area and charge pressure, each +- its step
NOMINAL, FD_STEPS = (1.0e-4, 0.6e6), (3e-9, 3.0)  # steps of 3e-5 and 5e-6 relative
FD_CASES = [(NOMINAL[0] + s0, NOMINAL[1] + s1) for s0, s1 in ((FD_STEPS[0], 0), (-FD_STEPS[0], 0),
                                                              (0, FD_STEPS[1]), (0, -FD_STEPS[1]))]
N_SWEEP = len(HEIGHTS) * len(AREAS)
LOCKED = N_SWEEP  # a strut that never opens (a huge charge pressure)
BAD = N_SWEEP + 1  # a data error (a non-finite charge pressure): must come back flagged, not dropped


@pytest.fixture(scope="module")
def batch(model):
    """One batched run: the 3 x 3 sweep (height-major), the locked strut, the bad case and the four
    finite-difference neighbours, all at once."""
    heights = [h for h in HEIGHTS for _ in AREAS] + [0.3, 0.3] + [0.3] * 4
    areas = [a for _ in HEIGHTS for a in AREAS] + [NOMINAL[0], NOMINAL[0]] + [c[0] for c in FD_CASES]
    charge = [NOMINAL[1]] * N_SWEEP + [60e6, float("nan")] + [c[1] for c in FD_CASES]
    strut = OleoPneumaticStrut(orifice_area=jnp.array(areas), charge_pressure=jnp.array(charge))
    return jax.jit(lambda: strut_drop(model, strut, 120.0, jnp.array(heights)))()


def sweep_table(obs, flags):
    """Per case of the sweep: height, orifice area, peaks and the run's status (failed cases stay in, flagged)."""
    rows = []
    for k in range(N_SWEEP):
        status = "ok" if bool(flags.ok[k]) else f"failed at step {int(flags.first_failure[k])}"
        rows.append({"height_m": HEIGHTS[k // len(AREAS)], "orifice_area_m2": AREAS[k % len(AREAS)],
                     "peak_strut_force_n": float(obs["strut"][k]), "peak_stroke_m": float(obs["stroke"][k]),
                     "peak_airframe_acc_ms2": float(obs["airframe_acc"][k]), "status": status})
    return rows


def test_energy_balance_and_convergence(batch):
    obs, rec, flags = batch
    good = np.arange(flags.ok.shape[0]) != BAD
    assert bool(jnp.all(flags.ok[good])), flags
    assert float(jnp.max(rec["start_residual"][good])) < 1e-9
    scale = 128.0 * 9.80665 * (0.4 + 0.2)  # m g (h + travel)
    err = np.max(np.abs(np.asarray(rec["balance"] - rec["balance0"])), axis=0)[good] / scale
    assert float(np.max(err)) < 1e-4, err
    assert float(obs["stroke"][LOCKED]) < 1e-3  # the locked strut does not stroke
    # the bad case is reported failed from its first step, and it leaves the others' numbers alone
    assert not bool(flags.ok[BAD]) and int(flags.first_failure[BAD]) == 0


def test_sweep_of_heights_and_orifice_areas(batch):
    obs, _, flags = batch
    table = sweep_table(obs, flags)
    assert len(table) == N_SWEEP and all(row["status"] == "ok" for row in table), table
    grid = {key: np.array([row[key] for row in table]).reshape(len(HEIGHTS), len(AREAS))
            for key in ("peak_strut_force_n", "peak_stroke_m", "peak_airframe_acc_ms2")}
    stroke, force, acc = grid["peak_stroke_m"], grid["peak_strut_force_n"], grid["peak_airframe_acc_ms2"]
    assert np.all((0.02 < stroke) & (stroke < 0.2))  # within the strut's 0.2 m travel
    # a higher drop strokes further and loads more, at every orifice
    assert np.all(np.diff(stroke, axis=0) > 0) and np.all(np.diff(force, axis=0) > 0)
    # a larger orifice damps less: more stroke, and since this strut's gas spring (not its orifice) sets the peak
    # (the peaks come late in the stroke) the energy the orifice no longer takes raises the peak force and load
    assert np.all(np.diff(stroke, axis=1) > 0) and np.all(np.diff(force, axis=1) > 0)
    assert np.all(np.diff(acc, axis=1) > 0)
    # the airframe feels the strut and gravity only: its peak acceleration is the peak strut force over its mass,
    # less g, to the Newton tolerance of every step
    np.testing.assert_allclose(acc, force / 120.0 - 9.80665, rtol=1e-8)


def test_locked_strut_is_the_plain_drop_rig(model, batch):
    """A strut that never opens is a stiff link: the rig with airframe + lower mass (independent assembly)."""
    obs = batch[0]
    plain = rom.drop_test(model, rom.DropCase(128.0, 0.3), settings=SETTINGS, check=False)
    ref = float(plain.peaks["tire_force"])
    assert abs(float(obs["tire"][LOCKED]) - ref) < 0.02 * ref


SOFT = (1e-3, 0.1)  # temperatures of the smooth peaks: stroke (m), airframe acceleration (m/s^2)


def smooth_peaks(rec):
    """(peak stroke, peak airframe acceleration) over the saves, as smooth maxima T log sum exp(x / T).

    The plain maximum has a kink wherever its step changes, and central differences straddling one are off by
    up to the step-to-step slope (0.7 % here); the smooth one is within T log(saves near the peak) of it."""
    return jnp.stack([t * jax.scipy.special.logsumexp(rec[key] / t, axis=0)
                      for key, t in zip(("stroke", "airframe_acc"), SOFT)])


def peaks(params, model, adjoint):
    """(orifice area, charge pressure) -> the smooth peaks of the drop from 0.3 m."""
    strut = OleoPneumaticStrut(orifice_area=params[0], charge_pressure=params[1])
    return smooth_peaks(strut_drop(model, strut, 120.0, 0.3, adjoint=adjoint)[1])


def test_gradients_through_the_discrete_adjoint_match_finite_differences(model, batch):
    """jax.jacrev through the whole run with the engine's reverse pass (integrators.DiscreteAdjoint), against
    central differences of the batched run's neighbouring cases.  Their own error, their step's h^2 term, falls
    as h^2 onto the adjoint's values (2e-5, 2e-6, 2e-7, 2e-8 relative at area steps of 1e-7 .. 3e-9 m^2)."""
    adjoint = itg.DiscreteAdjoint(store_substeps=True)
    jac = np.asarray(jax.jit(jax.jacrev(lambda p: peaks(p, model, adjoint)))(jnp.array(NOMINAL)))
    soft = np.asarray(smooth_peaks(batch[1]))
    k = BAD + 1
    fd = np.stack([(soft[:, k + 2 * j] - soft[:, k + 2 * j + 1]) / (2 * FD_STEPS[j]) for j in range(2)], axis=1)
    # the smooth peaks are the peaks to within their temperatures
    np.testing.assert_allclose(soft[:, :N_SWEEP], [batch[0]["stroke"][:N_SWEEP], batch[0]["airframe_acc"][:N_SWEEP]],
                               atol=0, rtol=0.05)
    # a larger orifice: more stroke, and (the gas spring setting the peak) a larger peak load; a higher charge
    # pressure: a stiffer gas spring, less stroke and a larger peak load
    np.testing.assert_array_equal(np.sign(jac), [[1, -1], [1, 1]])
    np.testing.assert_allclose(jac, fd, rtol=1e-7)


@pytest.mark.slow  # two more compilations of the reverse pass (about 40 s each)
def test_discrete_adjoint_equals_autodiff_through_the_scan(model):
    point = jnp.array(NOMINAL)
    ours = np.asarray(jax.jit(jax.jacrev(lambda p: peaks(p, model, itg.DiscreteAdjoint())))(point))
    stored = np.asarray(jax.jit(jax.jacrev(lambda p: peaks(p, model, itg.DiscreteAdjoint(store_substeps=True))))(point))
    np.testing.assert_allclose(stored, ours, rtol=1e-12)
    autodiff = np.asarray(jax.jit(jax.jacrev(lambda p: peaks(p, model, itg.CheckpointAdjoint())))(point))
    np.testing.assert_allclose(ours, autodiff, rtol=1e-8)


@pytest.mark.slow  # one more compilation
def test_batched_equals_single_run(model, batch):
    single = jax.jit(lambda: strut_drop(model, OleoPneumaticStrut(orifice_area=AREAS[0]), 120.0, 0.3))()
    k = len(AREAS)  # 0.3 m, the first area
    np.testing.assert_allclose(single[0]["stroke"], batch[0]["stroke"][k], rtol=1e-10)
    np.testing.assert_allclose(single[1]["airframe_acc"], batch[1]["airframe_acc"][:, k], rtol=1e-8, atol=1e-8)


# ----------------------------------------------------------------------------- diagnosis against the plain rig
# Recordings of strut drops, as a drop rig records them: the airframe's accelerometer (a:mass:z), 2.5 kHz, 0.2 s
# from touchdown, white noise NOISE rms.  The model given to the diagnosis is the plain rig (notebook 05's linear
# rig in contact, one mass of airframe + lower tube on the gear): everything but the strut.  For that model to be
# exact without the strut, the truth drops use its two simplifications (a massless gear and wheel, an undamped
# tire) and the linear gear ROM's wheel:z row.
DIAG_SETTINGS = rom.DropSettings(duration=0.2, dt=1e-4, save_every=4)
DIAG_HEIGHTS = {"train A": 0.2, "train B": 0.4, "validation": 0.3}
NOISE = 0.15  # m/s^2 rms
AIRFRAME, LOWER = 120.0, 8.0


def rig_parts():
    """The gear ROM at wheel:z (linear stand-in) and the massless, undamped Table 3 tire."""
    full = rom.synthetic_gear_rom(nonlinear=False)
    gear = rom.ModalROM(full.omega, full.zeta, np.asarray(full.phi)[[full.dof_index("wheel:z")]], ("wheel:z",),
                        meta={"source": "rom.synthetic_gear_rom, wheel:z row (synthetic stand-in)"})
    return gear, rom.Tire.paper(mass=0.0, inertia_xx=0.0, inertia_zz=0.0, vertical_damping=0.0)


def plain_rig_model(gear, tire, mass):
    """The rig in contact, x = [Z, q], as a rom.ModalROM at mass:z, wheel:z (gear deflection) and tire:z."""
    w, omega, zeta = np.asarray(gear.phi)[0], np.asarray(gear.omega), np.asarray(gear.zeta)
    e = np.r_[1.0, w]  # tire:z = Z + w.q
    m = np.diag(np.r_[mass, np.ones(w.size)])
    k = float(tire.vertical_stiffness) * np.outer(e, e) + np.diag(np.r_[0.0, omega**2])
    c = np.diag(np.r_[0.0, 2 * zeta * omega])
    lam, psi = scipy.linalg.eigh(k, m)  # mass-normalised
    om = np.sqrt(lam)
    rows = np.stack([psi[0], w @ psi[1:], e @ psi])
    return rom.ModalROM(om, np.diag(psi.T @ c @ psi) / (2 * om), rows, ("mass:z", "wheel:z", "tire:z"),
                        meta={"source": f"plain drop rig in contact, M = {mass:g} kg (no strut)"})


def rig_forces(tire, mass, height, t):
    """The rig's known inputs at (mass:z, wheel:z, tire:z): gravity and the rising ground's blocked force."""
    f = np.zeros((t.size, 3))
    f[:, 0] = -mass * 9.80665
    f[:, 2] = float(tire.vertical_stiffness) * np.sqrt(2 * 9.80665 * height) * t
    return f


def strut_recordings(gear, tire, seed=0):
    """The strut drops of DIAG_HEIGHTS as rom.Recordings; the smallest tire force (contact throughout?); and the
    noise-free airframe acceleration of a locked strut's drop from the validation height."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the massless-gear note of the drop rig
        rig = rom.DropRig.from_model(gear, tire, participation=np.zeros((3, gear.n_modes)), gear_mass=0.0)
    heights = jnp.array(list(DIAG_HEIGHTS.values()) + [DIAG_HEIGHTS["validation"]])
    strut = OleoPneumaticStrut(charge_pressure=jnp.array([0.6e6] * len(DIAG_HEIGHTS) + [60e6]))
    _, rec, flags = jax.jit(lambda: strut_drop(gear, strut, AIRFRAME, heights, lower_mass=LOWER,
                                               settings=DIAG_SETTINGS, rig=rig))()
    assert bool(jnp.all(flags.ok)), flags
    acc = np.concatenate([np.asarray(rec["start"].zdd[0])[None], np.asarray(rec["airframe_acc"])])
    t = np.arange(acc.shape[0]) * DIAG_SETTINGS.dt * DIAG_SETTINGS.save_every
    rng = np.random.default_rng(seed)
    out = {}
    for k, (name, h) in enumerate(DIAG_HEIGHTS.items()):
        f = rig_forces(tire, AIRFRAME + LOWER, h, t)
        out[name] = rom.Recording(
            t, inputs={"mass:z": f[:, 0], "tire:z": f[:, 2]},
            accelerations={"mass:z": acc[:, k] + NOISE * rng.normal(size=t.size)},
            comments=[f"synthetic stand-in strut drop ({AIRFRAME:g} kg on the strut, {LOWER:g} kg below, from "
                      f"{h:g} m): airframe accelerometer only, noise {NOISE:g} m/s^2 rms"])
    return out, float(np.min(np.asarray(rec["tire"]))), acc[:, -1]


def plain_rig_acceleration(rig_model, recording):
    f = np.column_stack([recording.inputs["mass:z"], np.zeros(recording.t.size), recording.inputs["tire:z"]])
    return np.asarray(identification.simulate_augmented(rig_model, f, recording.dt).a)[:, 0]


@pytest.fixture(scope="module")
def strut_drops():
    gear, tire = rig_parts()
    return (*strut_recordings(gear, tire), plain_rig_model(gear, tire, AIRFRAME + LOWER))


def test_plain_rig_model_holds_all_but_the_strut(strut_drops):
    """The model given to the diagnosis is right where it should be (a locked strut's drop) and far off the strut
    drops' recordings: a mismatch the diagnosis has to find."""
    recs, min_tire, locked, rig_model = strut_drops
    assert min_tire > 0  # the tire stays in contact: the plain rig's linear contact holds throughout
    plain = plain_rig_acceleration(rig_model, recs["validation"])
    # the locked strut (a stiff link: a 180 Hz airframe-on-tube mode the plain rig lacks) against the plain rig
    assert identification.nrmse(plain[:, None], locked[:, None]) < 0.05
    for name, rec in recs.items():
        measured = rec.accelerations["mass:z"]
        noise = NOISE / np.sqrt(np.mean(measured**2))  # the NRMSE of the noise alone
        misfit = identification.nrmse(plain_rig_acceleration(rig_model, rec)[:, None], measured[:, None])
        assert misfit > 20 * noise, (name, misfit, noise)


DIAG_LAWS = ("linear_stiffness", "quadratic_damping", "cubic_stiffness")


@pytest.mark.slow  # the diagnosis: about 3 min on 2 loaded cores (notebook 06 runs the same)
def test_diagnosis_flags_the_strut_and_does_not_claim_to_explain_it(strut_drops):
    """The strut is a spring and a damper in series with a body the plain model lacks; the diagnosis's laws act at
    one model DOF each, so none can be it.  What must hold: the mismatch is flagged, and the verdict is honest
    (not explained, the residual far above the noise)."""
    recs, _, _, rig_model = strut_drops
    diag = identification.diagnose([recs["train A"], recs["train B"]], [recs["validation"]], rig_model,
                                   laws=DIAG_LAWS, dofs=("mass:z", "wheel:z", "tire:z"),
                                   thresholds=identification.Thresholds(min_cycles=0.3), max_terms=2, synthetic=True,
                                   progress=None)
    assert diag.mismatch["significant"]
    assert diag.baseline_fit.nrmse_validation > 20 * diag.noise_floor
    assert not diag.explained and diag.residual_over_noise > 10, (diag.named, diag.residual_over_noise)
