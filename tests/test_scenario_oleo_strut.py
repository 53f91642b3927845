"""A user scenario on the engine: an oleo-pneumatic shock strut between an airframe mass and the gear.

The scenario is written the way a user would (no engine code): the strut law and a term of
``integrators.integrate_coupled`` that holds the drop rig's term (``rom.drop_term``) and adds the
airframe as a second rigid coordinate.  Checked against physics, not against itself: the energy
balance of the whole run, the locked-strut limit against the plain drop rig (an independent
assembly), batched runs against single runs, and the gradient of the stroke with respect to the
orifice area against central finite differences.  The gear is the synthetic stand-in gear ROM.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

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


def strut_drop(model, strut, airframe_mass, height, *, lower_mass=8.0, settings=SETTINGS):
    """Run the scenario from touchdown; (observed, per-save records, flags)."""
    x0 = jnp.zeros(jnp.broadcast_shapes(*(jnp.shape(leaf) for leaf in jax.tree.leaves(strut))))
    for _ in range(30):  # the free-fall stroke: F(x0, 0) = 0 on the stop (Newton, elementwise)
        f, slope = jax.jvp(lambda x: strut.force(x, 0.0), (x0,), (jnp.ones_like(x0),))
        x0 = x0 - f / slope
    gear = rom.drop_term(rom.DropRig.from_model(model), rom.DropCase(lower_mass, height), settings)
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
        dt = SETTINGS.dt
        absorbed = (0.5 * (fn0 + fn1) * (tau1 - tau0) - 0.5 * (fl0 + fl1) * jnp.sum(gear.w_y * (s1.q - s0.q), 0)
                    + 0.5 * dt * orifice * (jnp.abs(r0) ** 3 + jnp.abs(r1) ** 3)
                    + 0.5 * dt * jnp.sum(c_modal * (s0.v**2 + s1.v**2), 0) + 0.5 * jnp.sum((g0 + g1) * (s1.q - s0.q), 0))
        return {"absorbed": obs["absorbed"] + absorbed, "stroke": jnp.maximum(obs["stroke"], term.stroke(s1)[0]),
                "tire": jnp.maximum(obs["tire"], fn1)}

    def record(s, obs):
        return {"balance": energy(s) + obs["absorbed"], "stroke": term.stroke(s)[0], "airframe_acc": s.zdd[0]}

    zero = jnp.zeros(batch)
    obs0 = {"absorbed": zero, "stroke": zero + x0, "tire": zero}
    solver = itg.CoupledCacciolaMuscolino(rtol=settings.rtol, max_iterations=settings.max_iterations)
    _, obs, rec, flags = itg.integrate_coupled(term, solver, state0=start, dt=settings.dt, n_saves=settings.n_saves,
                                               save_every=settings.save_every, observe=observe, observed0=obs0,
                                               record=record)
    rec["balance0"], rec["start_residual"] = energy(start), start_residual
    return obs, rec, flags


# ----------------------------------------------------------------------------- checks
@pytest.fixture(scope="module")
def model():
    return rom.synthetic_gear_rom()


FD_AREA, FD_STEP = 1.0e-4, 1e-7  # orifice area (m^2) where the gradient is checked, its central-difference step


@pytest.fixture(scope="module")
def batch(model):
    """One batched run (a small sweep): three heights, two more orifice areas, a locked strut (a huge charge
    pressure) and the two finite-difference neighbours of FD_AREA."""
    heights = jnp.array([0.2, 0.3, 0.4, 0.3, 0.3, 0.3, 0.3, 0.3])
    orifices = jnp.array([1e-4, 1e-4, 1e-4, 0.7e-4, 1.4e-4, 1e-4, FD_AREA + FD_STEP, FD_AREA - FD_STEP])
    charge = jnp.array([0.6e6] * 5 + [60e6] + [0.6e6] * 2)
    strut = OleoPneumaticStrut(orifice_area=orifices, charge_pressure=charge)
    return jax.jit(lambda: strut_drop(model, strut, 120.0, heights))()


def test_energy_balance_and_convergence(batch):
    obs, rec, flags = batch
    assert bool(jnp.all(flags.ok)), flags
    assert float(jnp.max(rec["start_residual"])) < 1e-9
    scale = 128.0 * 9.80665 * (0.4 + 0.2)  # m g (h + travel)
    err = jnp.max(jnp.abs(rec["balance"] - rec["balance0"]), axis=0) / scale
    assert float(jnp.max(err)) < 1e-4, err
    # the strut strokes, more for a larger orifice (less damping) and a higher drop; the locked one does not
    stroke = np.asarray(obs["stroke"])
    assert 0.02 < stroke[1] < 0.2
    assert stroke[0] < stroke[1] < stroke[2] and stroke[3] < stroke[1] < stroke[4]
    assert stroke[5] < 1e-3


def test_locked_strut_is_the_plain_drop_rig(model, batch):
    """A strut that never opens is a stiff link: the rig with airframe + lower mass (independent assembly)."""
    obs = batch[0]
    plain = rom.drop_test(model, rom.DropCase(128.0, 0.3), settings=SETTINGS, check=False)
    ref = float(plain.peaks["tire_force"])
    assert abs(float(obs["tire"][5]) - ref) < 0.02 * ref


@pytest.mark.slow  # the reverse pass compiles in about a minute; the saved notebook 06 shows the same check
def test_gradient_of_stroke_wrt_orifice_area_matches_finite_differences(model, batch):
    """jax.grad through the whole run (60 ms, near the largest stroke) against central differences of the
    batched run's two neighbouring cases, saved at the same instant."""
    short = rom.DropSettings(duration=0.06, dt=1e-4, save_every=10)

    def stroke_at_60ms(area):
        return strut_drop(model, OleoPneumaticStrut(orifice_area=area), 120.0, 0.3, settings=short)[1]["stroke"][-1]

    grad = float(jax.jit(jax.grad(stroke_at_60ms))(FD_AREA))
    k = int(round(0.06 / (SETTINGS.dt * SETTINGS.save_every))) - 1  # the save at 60 ms (saves start one block in)
    stroke = batch[1]["stroke"]
    fd = float((stroke[k, 6] - stroke[k, 7]) / (2 * FD_STEP))
    assert grad > 0  # a larger orifice damps less: more stroke
    np.testing.assert_allclose(grad, fd, rtol=1e-4)


@pytest.mark.slow  # one more compilation
def test_batched_equals_single_run(model, batch):
    single = jax.jit(lambda: strut_drop(model, OleoPneumaticStrut(orifice_area=0.7e-4), 120.0, 0.3))()
    np.testing.assert_allclose(single[0]["stroke"], batch[0]["stroke"][3], rtol=1e-10)
    np.testing.assert_allclose(single[1]["airframe_acc"], batch[1]["airframe_acc"][:, 3], rtol=1e-8, atol=1e-8)
