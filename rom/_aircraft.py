"""Longitudinal flight of the UAV with the flexible composite wing (seed 001, section 4).

Rigid body (earth frame X forward, H up; body axes x forward, z up; pitch
theta and pitch rate q nose-up positive), state ``[X, H, u, w, theta, q]``:

    u' = Fx/m - g sin(theta) + w q        X' = u cos(theta) - w sin(theta)
    w' = Fz/m - g cos(theta) - u q        H' = u sin(theta) + w cos(theta)
    theta' = q                            q' = M / Iyy

integrated by classical RK4 (as in the paper).  Forces: both half-wings by
strips (:mod:`rom.aero._strip`) from the (stand-in) tables, a horizontal tail
with elevator and downwash, fuselage drag, thrust along the body axis.  The
UAV data (160 kg, Iyy, tail, thrust) are stand-in values for a 160 kg UAV --
the seed publishes only the mass and the maximum speed.

Fluid-structure coupling per time step t_k -> t_k+1 (the paper's steps 1-6,
Fig. 14): the unknown is the wing state s = (q, q') at t_k+1.  For a guess s,
(1) the rigid body is advanced by RK4 with the wing state linear in time
between s_k and s; (2) the aerodynamic loads at t_k+1 are computed from the
new flight state and the wing deformation s (twist, bending slope, plunge
rate); (3) the nonlinear wing ROM is advanced by the transition-matrix
(Cacciola-Muscolino) step under loads linear between p_k and p_k+1 (its own
Newton on the cubic stiffness); (4-5) the new wing deflections go back to the
fluid.  The loop is a (chord-)Newton iteration on s - G(s) = 0 with the
Jacobian of G taken once per step (forward mode), inside ``lax.while_loop``,
until ||dq|| <= atol + rtol ||q|| (the paper's CRIT, eq. 21); the number of
iterations and the convergence flag are reported every step.  (6) The
converged loads are the loads at t_k+1 for the next step.  Without this
implicit treatment the strong aerodynamic damping of the light wing (modal
damping ~ rho V S CL_alpha / m_modal) makes a plain fixed-point iteration
diverge at flight step sizes.  Derivatives use the implicit-function theorem on
the converged state, never the iterations.

The step is :func:`integrators.integrate_partitioned`'s: :class:`FlightSystem` is its term
(rigid body + aero + wing ROM), :class:`MissionController` (the autopilot) its discrete
controller, whose touchdown rule freezes the run; the mission refreshes the coupling
Jacobian every 25 steps (and after a step that needed more than 4 iterations), the gust
encounters (:mod:`rom._gust`) every step.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Optional

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer
from jaxtyping import Array, Float

import integrators as itg

from ._model import ModalROM
from .aero import AeroTables, StripModel, WingPlanform, naca4415_standin_tables, strip_loads, strip_model
from .aero._strip import dof_forces

G0 = 9.80665


def isa_density(h):
    """ISA troposphere density (kg/m^3) at geometric altitude h (m)."""
    return 1.225 * (1.0 - 2.25577e-5 * h) ** 4.2559


class Aircraft(eqx.Module):
    """Stand-in 160 kg UAV (seed 001: max weight 160 kg, max speed 370 km/h)."""

    mass_kg: float = 160.0
    iyy_kg_m2: float = 60.0
    x_wing_m: float = -0.03  # wing quarter chord relative to the cg (forward +)
    x_tail_m: float = -2.0
    tail_area_m2: float = 0.30
    tail_lift_slope: float = 3.8  # per rad
    tail_efficiency: float = 0.9
    tail_incidence_deg: float = -1.0
    downwash_slope: float = 0.35
    elevator_effectiveness: float = 0.45
    elevator_limit_deg: float = 25.0
    body_cd0: float = 0.022  # fuselage + interference, on the wing area
    tail_cd0: float = 0.010
    thrust_max_n: float = 1800.0

    def __check_init__(self):
        for name in ("mass_kg", "iyy_kg_m2", "tail_area_m2", "thrust_max_n"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"Aircraft.{name} must be > 0, got {getattr(self, name)}")


class Loads(eqx.Module):
    """Aerodynamic/propulsive loads and flow quantities at one instant."""

    fx: Any
    fz: Any
    moment: Any
    airspeed: Any
    alpha: Any  # rad, rigid-body angle of attack at the wing
    qbar: Any
    load_factor: Any
    wing_lift: Any  # N, one half-wing (the tested composite wing)
    wing_drag: Any
    wing_moment: Any  # N m, one half-wing, section moments about c/4
    strip_fz: Any  # N, vertical strip loads on the ROM (aero + inertia relief)
    dof_force: Any  # N / N m at the ROM DOFs
    modal_load: Any
    table_saturated: Any  # a strip angle of attack outside the table's range (clamped)


class FlightSystem(itg.AbstractPartitionedTerm):
    """Aircraft + wing ROM (or rigid wing) + aero tables + coupling settings.

    ``wing=None`` flies the rigid wing.  ``gust`` is any module with
    ``vertical_velocity(x_earth)`` (m/s, up positive) or None.  As an
    :class:`integrators.AbstractPartitionedTerm`: x the rigid body, the modes the wing's,
    controls :class:`ControlInputs`, ``aux`` the :class:`Loads`.
    """

    aircraft: Aircraft
    tables: AeroTables
    strip: StripModel
    wing: Optional[ModalROM]
    strip_mass: Float[Array, " s"]
    gust: Any = None
    rtol: float = 1e-9
    atol: float = 1e-13
    max_coupling_iterations: int = eqx.field(static=True, default=30)

    @property
    def rigid(self) -> bool:
        return self.wing is None

    @property
    def n_modes(self) -> int:
        return 0 if self.wing is None else self.wing.n_modes

    # -- the partitioned term (integrators.integrate_partitioned) ----------------
    @property
    def omega(self):
        return jnp.zeros((0,)) if self.wing is None else self.wing.omega

    @property
    def zeta(self):
        return jnp.zeros((0,)) if self.wing is None else self.wing.zeta

    def gamma(self, q):
        return q if self.wing is None else self.wing.gamma(q)

    def rate(self, t, x, q, v, controls, args):
        return self.rhs_and_loads(x, q, v, controls.elevator, controls.thrust)

    def modal_load(self, t, x, q, v, controls, aux, args):
        return aux.modal_load

    def record(self, t, state, aux, controls, args) -> FlightRecord:
        ld = aux
        return FlightRecord(state.x, ld.airspeed, ld.alpha, ld.load_factor, ld.wing_lift, ld.wing_drag,
                            ld.wing_moment, self.tip_deflection(state.q), self.tip_twist(state.q),
                            self.root_bending_moment(ld, state.q, state.v), controls.elevator, controls.thrust,
                            ld.table_saturated, state.q, ld.dof_force)

    def coupling_solver(self, jacobian_every: int = 1) -> itg.PartitionedCacciolaMuscolino:
        """The coupled step with this system's tolerances (the paper's CRIT, eq. 21)."""
        return itg.PartitionedCacciolaMuscolino(rtol=self.rtol, atol=self.atol,
                                                max_iterations=self.max_coupling_iterations,
                                                jacobian_every=jacobian_every)

    def partitioned_solver(self, solver: "str | itg.AbstractPartitionedSolver" = "cacciola_muscolino",
                           jacobian_every: int = 1) -> itg.AbstractPartitionedSolver:
        """The step a flight runs: ``"cacciola_muscolino"`` (:meth:`coupling_solver`), ``"etdrk4"``
        (:class:`integrators.PartitionedETDRK4`, explicit) or an :class:`integrators.AbstractPartitionedSolver`."""
        if isinstance(solver, itg.AbstractPartitionedSolver):
            return solver
        if solver == "cacciola_muscolino":
            return self.coupling_solver(jacobian_every)
        if solver == "etdrk4":
            return itg.PartitionedETDRK4()
        raise ValueError(f"solver must be 'cacciola_muscolino', 'etdrk4' or an integrators.AbstractPartitionedSolver, "
                         f"got {solver!r}")

    # -- loads ----------------------------------------------------------------
    def _gust(self, x):
        if self.gust is None:
            return jnp.zeros_like(x)
        return self.gust.vertical_velocity(x)

    def loads(self, rb, qw, vw, elevator, thrust) -> Loads:
        ac = self.aircraft
        X, H, u, w, th, qp = (rb[i] for i in range(6))
        rho = isa_density(H)
        c, s = jnp.cos(th), jnp.sin(th)
        wg = self._gust(X + ac.x_wing_m * c)
        ur, wr = u - wg * s, w - wg * c + qp * ac.x_wing_m
        vel = jnp.sqrt(ur**2 + wr**2)
        alpha = jnp.arctan2(-wr, ur)
        qbar = 0.5 * rho * vel**2
        if self.wing is None:
            y_el = jnp.zeros(self.strip.twist_rows.shape[1], rb.dtype)
            yd_el = y_el
        else:
            y_el = self.wing.displacement(qw)
            yd_el = self.wing.displacement(vw)
        sl = strip_loads(self.strip, self.tables, alpha, qbar, vel, y_el, yd_el)
        ca, sa = jnp.cos(alpha), jnp.sin(alpha)
        lift_v = sl.lift * jnp.cos(sl.slope)
        fz_aero = lift_v * ca + sl.drag * sa
        fx_w = 2.0 * (jnp.sum(lift_v) * sa - jnp.sum(sl.drag) * ca)
        fz_w = 2.0 * jnp.sum(fz_aero)
        m_w = 2.0 * jnp.sum(sl.pitch_moment) + ac.x_wing_m * fz_w
        # horizontal tail: downwash from the wing angle, pitch-rate and gust at the tail
        wgt = self._gust(X + ac.x_tail_m * c)
        ut, wt = u - wgt * s, w - wgt * c + qp * ac.x_tail_m
        flow_t = jnp.arctan2(-wt, ut)
        eps = ac.downwash_slope * (alpha - jnp.radians(-4.0))
        alpha_t = flow_t - eps + jnp.radians(ac.tail_incidence_deg)
        cl_t = ac.tail_lift_slope * (alpha_t + ac.elevator_effectiveness * elevator)
        qbar_t = 0.5 * rho * (ut**2 + wt**2) * ac.tail_efficiency
        l_t = qbar_t * ac.tail_area_m2 * cl_t
        d_t = qbar_t * ac.tail_area_m2 * (ac.tail_cd0 + cl_t**2 / (np.pi * 4.0 * 0.8))
        fx_t = l_t * jnp.sin(flow_t) - d_t * jnp.cos(flow_t)
        fz_t = l_t * jnp.cos(flow_t) + d_t * jnp.sin(flow_t)
        s_ref = 2.0 * self.strip.half_area
        d_b = qbar * s_ref * ac.body_cd0
        fx = fx_w + fx_t - d_b * ca + thrust
        fz = fz_w + fz_t + d_b * sa
        moment = m_w + ac.x_tail_m * fz_t
        n_z = fz / (ac.mass_kg * G0)
        strip_fz = fz_aero - self.strip_mass * n_z * G0
        f_dof = dof_forces(self.strip, strip_fz, sl.torsion)
        p = jnp.zeros((0,), rb.dtype) if self.wing is None else self.wing.modal_load(f_dof)
        lo, hi = self.tables.table.ranges[1]
        alpha_deg = jnp.degrees(sl.alpha)
        saturated = jnp.any((alpha_deg < lo) | (alpha_deg > hi))
        return Loads(fx, fz, moment, vel, alpha, qbar, n_z, jnp.sum(lift_v), jnp.sum(sl.drag),
                     jnp.sum(sl.pitch_moment), strip_fz, f_dof, p, saturated)

    def rigid_body_rhs(self, rb, qw, vw, elevator, thrust):
        """d/dt [X, H, u, w, theta, q] (module docstring)."""
        return self.rhs_and_loads(rb, qw, vw, elevator, thrust)[0]

    def rhs_and_loads(self, rb, qw, vw, elevator, thrust):
        ac = self.aircraft
        ld = self.loads(rb, qw, vw, elevator, thrust)
        X, H, u, w, th, qp = (rb[i] for i in range(6))
        c, s = jnp.cos(th), jnp.sin(th)
        du = ld.fx / ac.mass_kg - G0 * s + w * qp
        dw = ld.fz / ac.mass_kg - G0 * c - u * qp
        return jnp.stack([u * c - w * s, u * s + w * c, du, dw, qp, ld.moment / ac.iyy_kg_m2]), ld

    def wing_acceleration(self, qw, vw, p):
        """q'' of the wing ROM under modal load p."""
        m = self.wing
        assert m is not None  # a flexible system
        return p - 2 * m.zeta * m.omega * vw - m.static_force(qw)

    def root_bending_moment(self, ld: Loads, qw, vw):
        """Wing-root bending moment (N m) by force summation: aero + inertia (rigid and elastic)."""
        y = self.strip.y
        if self.wing is None:
            return jnp.sum(y * ld.strip_fz)
        acc = self.wing.displacement(self.wing_acceleration(qw, vw, ld.modal_load))
        return jnp.sum(y * (ld.strip_fz - self.strip_mass * (self.strip.plunge_rows @ acc)))

    def tip_deflection(self, qw):
        if self.wing is None:
            return jnp.zeros(())
        return self.strip.tip_z_row @ self.wing.displacement(qw)

    def tip_twist(self, qw):
        """Elastic twist (rad, nose-up) of the outermost strip (area6); zero for the rigid wing or a wing ROM
        without twist rows."""
        if self.wing is None:
            return jnp.zeros(())
        return self.strip.twist_rows[-1] @ self.wing.displacement(qw)


def flight_system(
    wing: Optional[ModalROM] = None,
    *,
    rigid: bool = False,
    aircraft: Aircraft | None = None,
    tables: AeroTables | None = None,
    planform: WingPlanform | None = None,
    wing_mass_kg: float | None = None,
    gust=None,
    rtol: float = 1e-9,
    max_coupling_iterations: int = 30,
    table_q_policy: str = "clamp",
) -> FlightSystem:
    """Assemble a :class:`FlightSystem`; ``wing=None`` uses the stand-in wing ROM.

    ``rigid=True`` flies the jig-shape (rigid) wing.  The wing mass for the
    inertia relief comes from ``wing_mass_kg``, else ``wing.meta["wing_mass_kg"]``,
    else 0.4 kg (the stand-in's), spread in proportion to strip area.

    ``table_q_policy``: what the default tables do beyond their dynamic-pressure range (0..200 psf):
    ``"clamp"`` (hold the 200 psf coefficients), ``"extrapolate"`` (linear in q from the last interval) or
    ``"error"`` (stop with an error). Clamping and extrapolation are reported: :func:`mission_envelope` counts
    the steps flown beyond the range. The angle-of-attack axis is always clamped and flagged per step
    (``Loads.table_saturated``): intermediate coupling iterates may leave it.
    """
    from .aero import EDGE_POLICIES

    if table_q_policy not in EDGE_POLICIES:
        raise ValueError(f"table_q_policy must be one of {EDGE_POLICIES}, got {table_q_policy!r}")
    from .aero import standin_wing_rom

    planform = WingPlanform() if planform is None else planform
    wing = standin_wing_rom(planform) if wing is None else wing
    if not isinstance(wing, ModalROM):
        raise TypeError(f"wing must be a rom.ModalROM, got {type(wing).__name__}")
    strip = strip_model(wing, planform)
    if tables is None:
        # clamp on both axes inside the coupled iteration (intermediate Newton iterates may leave the
        # table); excursions of the converged state are counted in Loads.table_saturated and reported
        tables = naca4415_standin_tables(
            span_m=2 * planform.semi_span_m, area_m2=2 * planform.half_area_m2, mean_chord_m=planform.mean_chord_m,
            edge=(table_q_policy, "clamp"),
        )
    if wing_mass_kg is None:
        wing_mass_kg = float(wing.meta.get("wing_mass_kg", 0.4))
    edges, y = planform.stations()
    area = planform.chord(y) * np.diff(edges)
    strip_mass = jnp.asarray(wing_mass_kg * area / area.sum())
    # omega / zeta are properties read from the wing; pyright's dataclass view counts the base's
    # eqx.AbstractVar declarations as __init__ fields
    return FlightSystem(  # pyright: ignore[reportCallIssue]
        aircraft=Aircraft() if aircraft is None else aircraft,
        tables=tables,
        strip=strip,
        wing=None if rigid else wing,
        strip_mass=strip_mass,
        gust=gust,
        rtol=rtol,
        max_coupling_iterations=max_coupling_iterations,
    )


# -- the coupled step: the flight system as a partitioned term ------------------


class ControlInputs(eqx.Module):
    """Elevator (rad) and thrust (N), held over a step."""

    elevator: Any
    thrust: Any


class FlightRecord(eqx.Module):
    """What a flight keeps per step (at the step's end): flight state, flow, wing loads and shape, controls."""

    rb: Any  # X, H, u, w, theta, q
    airspeed: Any
    alpha: Any
    load_factor: Any
    wing_lift: Any
    wing_drag: Any
    wing_moment: Any
    tip_z: Any
    tip_twist: Any
    root_moment: Any
    elevator: Any
    thrust: Any
    table_saturated: Any
    qw: Any
    dof_force: Any


def flight_start(sys: FlightSystem, rb, qw, controls: ControlInputs) -> itg.PartitionedState:
    """The engine's state at flight state ``rb`` with the wing at rest in ``qw`` (modal load included)."""
    rb = jnp.asarray(rb, jnp.float64)
    qw = jnp.asarray(qw, rb.dtype)
    return itg.partitioned_state(sys, rb, qw, jnp.zeros_like(qw), controls)


# -- static solutions ----------------------------------------------------------


@eqx.filter_jit
def static_deflection(model: ModalROM, forces, iterations: int = 50):
    """Static ROM solution: q with omega^2 q + gamma(q) = phi^T f (Newton from rest, at most ``iterations``
    updates, differentiable by the implicit-function theorem). Returns (q, residual norm, N)."""
    p = model.modal_load(jnp.asarray(forces, model.omega.dtype))

    def residual_and_tangent(q, model_and_load):
        m, load = model_and_load
        return m.static_force(q) - load, jnp.diag(m.omega**2) + m.gamma_jacobian(q)

    q = itg.newton_root(lambda q, ml: residual_and_tangent(q, ml)[0], jnp.zeros_like(p), (model, p),
                        tol=1e-13 * (jnp.linalg.norm(p) + 1e-300), max_steps=iterations,
                        residual_and_jacobian=residual_and_tangent).value
    return q, jnp.linalg.norm(model.static_force(q) - p)


class StaticAeroelastic(NamedTuple):
    """Static aeroelastic wing equilibrium: modal deflection, residual norm (modal force, N m), and whether
    the residual is below ``rtol`` x the modal load (and finite)."""

    q: Any
    residual: Any
    converged: Any


def static_aeroelastic_solution(sys: FlightSystem, rb, elevator, thrust, iterations: int = 30,
                                rtol: float = 1e-8) -> StaticAeroelastic:
    """Wing deflection in static equilibrium with its own aerodynamic load at flight state ``rb``.

    Newton (at most ``iterations`` updates, differentiable by the implicit-function theorem) from the
    undeformed wing; the residual of the result is checked (``converged``), so a failure is reported
    instead of handing an unconverged shape on."""
    if sys.rigid:
        z = jnp.zeros((), rb.dtype)
        return StaticAeroelastic(jnp.zeros((0,), rb.dtype), z, jnp.array(True))
    zero = jnp.zeros(sys.n_modes, rb.dtype)

    def res(q, state=(sys, rb, elevator, thrust)):
        s, rb_, elev, thr = state
        return s.wing.static_force(q) - s.loads(rb_, q, zero, elev, thr).modal_load

    scale0 = jnp.linalg.norm(sys.loads(rb, zero, zero, elevator, thrust).modal_load)
    q = itg.newton_root(res, zero, (sys, rb, elevator, thrust), tol=1e-13 * scale0 + 1e-300,
                        max_steps=iterations).value
    r = jnp.linalg.norm(res(q))
    scale = jnp.linalg.norm(sys.loads(rb, q, zero, elevator, thrust).modal_load)
    ok = jnp.isfinite(r) & jnp.all(jnp.isfinite(q)) & (r <= rtol * scale + 1e-12)
    return StaticAeroelastic(q, r, ok)


def static_aeroelastic(sys: FlightSystem, rb, elevator, thrust, iterations: int = 30):
    """The deflection of :func:`static_aeroelastic_solution` (check its ``converged`` where it matters)."""
    return static_aeroelastic_solution(sys, rb, elevator, thrust, iterations).q


class TrimResult(eqx.Module):
    """Steady level flight: state, controls, wing deflection and residual accelerations."""

    rb: Float[Array, " 6"]
    alpha: Any
    elevator: Any
    thrust: Any
    qw: Any
    residual_accel_g: Any  # max |u'|, |w'|, |q'| * 1 m, |tip z''| over g
    converged: Any
    loads: Loads


def _level_rb(alpha, speed, altitude):
    return jnp.stack(
        [jnp.zeros_like(alpha), altitude + 0 * alpha, speed * jnp.cos(alpha), -speed * jnp.sin(alpha), alpha, 0 * alpha]
    )


def trim(sys: FlightSystem, speed, altitude, iterations: int = 40) -> TrimResult:
    """Trim for steady level flight at ``speed`` (m/s, airspeed) and ``altitude`` (m).

    Unknowns: angle of attack, elevator, thrust and (flexible wing) the static
    aeroelastic wing deflection q: omega^2 q + gamma(q) = phi^T f(q).  Newton
    (``integrators.newton_root``, at most ``iterations`` updates), whose last, implicit-function update
    makes derivatives w.r.t. the system (e.g. the cubic stiffness) exact.
    """
    speed = jnp.asarray(speed, jnp.float64)
    altitude = jnp.asarray(altitude, jnp.float64)
    if not isinstance(speed, Tracer) and not bool(jnp.all(speed > 0)):
        raise ValueError(f"speed must be a positive airspeed in m/s, got {speed}")
    l = sys.n_modes

    def residual(x, sys_):
        alpha, elev, thr = x[0], x[1], x[2] * 1000.0
        qw = x[3:]
        rb = _level_rb(alpha, speed, altitude)
        zero = jnp.zeros(l, x.dtype)
        d, ld = sys_.rhs_and_loads(rb, qw, zero, elev, thr)
        r = [jnp.stack([d[2], d[3], d[5]]) / G0]
        if l:
            r.append((sys_.wing.static_force(qw) - ld.modal_load) / sys_.wing.omega**2)
        return jnp.concatenate(r), (d, ld)

    x0 = jnp.concatenate([jnp.array([0.0, 0.0, 0.3]), jnp.zeros(l)])
    # the residual is in g and in metres of modal deflection; ``ok`` below judges the trim by its
    # accelerations, whatever the iteration's own flag says
    x = itg.newton_root(lambda y, sys_: residual(y, sys_)[0], x0, sys, tol=1e-12, max_steps=iterations).value
    alpha, elev, thr, qw = x[0], x[1], x[2] * 1000.0, x[3:]
    rb = _level_rb(alpha, speed, altitude)
    zero = jnp.zeros(l, x.dtype)
    _, (d, ld) = residual(x, sys)
    acc = [jnp.abs(d[2]), jnp.abs(d[3]), jnp.abs(d[5]) * 1.0]
    if l:
        acc.append(jnp.abs(sys.tip_deflection(sys.wing_acceleration(qw, zero, ld.modal_load))))
    res = jnp.max(jnp.stack(acc)) / G0
    ok = (
        (res < 1e-6)
        & jnp.all(jnp.isfinite(x))
        & (jnp.abs(elev) < jnp.radians(sys.aircraft.elevator_limit_deg))
        & (thr >= 0)
    )
    return TrimResult(rb, alpha, elev, thr, qw, res, ok, ld)


# -- the 9-step mission (seed 001, Fig. 15) -------------------------------------

PHASES = (
    "catapult take-off (pitch 7 deg)",
    "climb (pitch 11 deg) to 1000 m",
    "hold 1000 m at 100 m/s",
    "descend (pitch -6 deg) to 500 m",
    "hold 500 m at 150 m/s",
    "climb (pitch 11 deg) to 750 m",
    "hold 750 m at 100 m/s",
    "descend (pitch -6 deg) to the approach",
    "landing (flare)",
)


class Mission(eqx.Module):
    """Targets and leg lengths of the seed's mission; hold legs last ``hold_s`` seconds.

    ``settle_s``: the hold errors are measured from this long after a hold leg
    starts to its end (the capture transient is not part of the hold).
    """

    hold_s: float = 60.0
    settle_s: float = 20.0
    takeoff_pitch_deg: float = 7.0
    climb_pitch_deg: float = 11.0
    descent_pitch_deg: float = -6.0
    altitudes_m: tuple = (1000.0, 500.0, 750.0)
    speeds_m_s: tuple = (100.0, 150.0, 100.0)
    climb_speed_m_s: float = 100.0
    approach_speed_m_s: float = 60.0
    catapult_speed_m_s: float = 50.0
    catapult_height_m: float = 2.0
    capture_m: float = 60.0
    approach_height_m: float = 60.0

    def __check_init__(self):
        if not (self.hold_s > 0 and self.settle_s >= 0 and self.settle_s < self.hold_s):
            raise ValueError(f"need hold_s > settle_s >= 0, got hold_s={self.hold_s}, settle_s={self.settle_s}")
        if min(self.speeds_m_s) <= 0 or self.catapult_speed_m_s <= 0 or self.approach_speed_m_s <= 0:
            raise ValueError(f"mission speeds must be positive (m/s), got {self.speeds_m_s}, "
                             f"catapult {self.catapult_speed_m_s}, approach {self.approach_speed_m_s}")
        if min(self.altitudes_m) <= self.approach_height_m:
            raise ValueError(f"hold altitudes must lie above the approach height, got {self.altitudes_m}")

    def duration_estimate(self) -> float:
        h1, h2, h3 = self.altitudes_m
        climb = (h1 + (h3 - h2)) / 15.0 + 20.0
        descent = (h1 - h2) / 10.0 + h3 / 8.0 + 60.0
        return 3 * self.hold_s + climb + descent + 60.0


class Autopilot(eqx.Module):
    """Pitch-attitude hold (PI + pitch damper) under altitude / vertical-speed hold, speed hold by thrust.

    Gains are scaled with qbar_ref / qbar (elevator) and V_ref / V (altitude) so
    one set works from the catapult (50 m/s) to 150 m/s.
    """

    k_theta: float = 1.2  # rad elevator per rad pitch error
    ki_theta: float = 0.8  # per s
    k_q: float = 0.35  # rad per rad/s
    k_h: float = 0.25  # (m/s) climb-rate command per m altitude error
    hdot_max: float = 15.0
    k_hdot: float = 0.012  # rad pitch per m/s climb-rate error
    ki_hdot: float = 0.004  # rad/s pitch bias per m/s climb-rate error
    k_v: float = 0.6  # 1/s: thrust = m * k_v * speed error (+ feed-forward + integral)
    ki_v: float = 0.08
    pitch_rate_limit_deg_s: float = 3.0
    qbar_ref: float = 5560.0
    v_ref: float = 100.0


class APState(eqx.Module):
    phase: Any
    timer: Any
    int_theta: Any
    theta_bias: Any
    int_speed: Any
    theta_cmd: Any
    landed: Any
    touchdown: Any  # (time, sink rate, airspeed, pitch)


class MissionController(itg.AbstractController):
    """The autopilot flying the mission, as the engine's discrete controller; touchdown freezes the run.

    A touchdown in the landing leg records (time, sink rate, airspeed, pitch) and the next step
    freezes; one in any other leg (a crash) freezes at once.
    """

    system: FlightSystem
    mission: Mission
    autopilot: Autopilot

    def init(self, t0, state, args) -> APState:
        z = jnp.zeros(())
        th0 = jnp.radians(self.mission.takeoff_pitch_deg)
        return APState(jnp.array(0, jnp.int32), z, z, z, z, th0, jnp.array(False), jnp.zeros(4))

    def __call__(self, t, dt, state, controller_state, args):
        elevator, thrust, new, _, _ = _autopilot(self.system, self.mission, self.autopilot, controller_state,
                                                 state.x, dt)
        return ControlInputs(elevator, thrust), new

    def settle(self, t1, end, aux, before: APState, after: APState, args):
        rb = end.x
        touch = (rb[1] <= 0.0) & ~before.landed
        hdot = rb[2] * jnp.sin(rb[4]) + rb[3] * jnp.cos(rb[4])
        landed = before.landed | (touch & (before.phase == 8))
        crash = touch & (before.phase != 8)
        td = jnp.where(touch, jnp.stack([t1, hdot, aux.airspeed, rb[4]]), before.touchdown)
        after = APState(after.phase, after.timer, after.int_theta, after.theta_bias, after.int_speed,
                        after.theta_cmd, landed, td)
        return after, before.landed | crash


def _autopilot(sys: FlightSystem, mission: Mission, ap: Autopilot, st: APState, rb, dt):
    """Controls for the coming step (zero-order hold) and the updated autopilot state."""
    ac = sys.aircraft
    X, H, u, w, th, qp = (rb[i] for i in range(6))
    vel = jnp.sqrt(u**2 + w**2)
    alpha = jnp.arctan2(-w, u)
    hdot = u * jnp.sin(th) + w * jnp.cos(th)
    rho = isa_density(H)
    qbar = 0.5 * rho * vel**2
    ph = st.phase
    alts = jnp.array(mission.altitudes_m)
    spds = jnp.array(mission.speeds_m_s)
    hold_idx = jnp.clip((ph - 2) // 2, 0, 2)
    is_hold = (ph == 2) | (ph == 4) | (ph == 6)
    h_ref = alts[hold_idx]
    hdot_hold = jnp.clip(ap.k_h * (h_ref - H), -ap.hdot_max, ap.hdot_max)
    hdot_land = -jnp.clip(0.4 + 0.1 * H, 0.4, 6.0)
    use_hdot = is_hold | (ph == 8)
    hdot_cmd = jnp.where(ph == 8, hdot_land, hdot_hold)
    hdot_err = hdot_cmd - hdot
    vscale = ap.v_ref / jnp.maximum(vel, 30.0)
    theta_hold = st.theta_bias + ap.k_hdot * vscale * hdot_err
    pitch_table = jnp.radians(jnp.array([
        mission.takeoff_pitch_deg, mission.climb_pitch_deg, 0.0, mission.descent_pitch_deg, 0.0,
        mission.climb_pitch_deg, 0.0, mission.descent_pitch_deg, 0.0]))
    theta_cmd = jnp.where(use_hdot, theta_hold, pitch_table[ph])
    theta_cmd = jnp.clip(theta_cmd, jnp.radians(-12.0), jnp.radians(15.0))
    # rate limit of the attitude command (gentle pull-ups: ~0.5-0.8 g increments)
    step_max = jnp.radians(ap.pitch_rate_limit_deg_s) * dt
    theta_cmd = st.theta_cmd + jnp.clip(theta_cmd - st.theta_cmd, -step_max, step_max)
    e_th = theta_cmd - th
    gain = jnp.clip(ap.qbar_ref / jnp.maximum(qbar, 1.0), 0.25, 8.0)
    lim = jnp.radians(ac.elevator_limit_deg)
    elev_raw = gain * (-ap.k_theta * e_th - ap.ki_theta * st.int_theta + ap.k_q * qp)
    elevator = jnp.clip(elev_raw, -lim, lim)
    # speed hold by thrust (feed-forward: weight component along the path + drag estimate)
    v_table = jnp.array([mission.climb_speed_m_s, mission.climb_speed_m_s, spds[0], spds[0], spds[1],
                         spds[2], spds[2], mission.approach_speed_m_s, mission.approach_speed_m_s - 5.0])
    v_cmd = v_table[ph]
    gamma = th - alpha
    w_n = ac.mass_kg * G0
    s_ref = 2.0 * sys.strip.half_area
    cl_est = w_n * jnp.cos(gamma) / jnp.maximum(qbar * s_ref, 1.0)
    drag_est = qbar * s_ref * (0.04 + cl_est**2 / (np.pi * 6.9 * 0.8))
    thrust_raw = w_n * jnp.sin(gamma) + drag_est + ac.mass_kg * (ap.k_v * (v_cmd - vel) + st.int_speed)
    thrust_raw = jnp.where(ph == 0, ac.thrust_max_n, thrust_raw)
    thrust = jnp.clip(thrust_raw, 0.0, ac.thrust_max_n)
    # integrators with anti-windup
    int_theta = jnp.where(jnp.abs(elev_raw) < lim, st.int_theta + dt * e_th, st.int_theta)
    int_speed = jnp.where((thrust_raw > 0) & (thrust_raw < ac.thrust_max_n) & (jnp.abs(v_cmd - vel) < 3.0),
                          st.int_speed + dt * ap.ki_v * (v_cmd - vel), st.int_speed)
    theta_bias = jnp.where(use_hdot, st.theta_bias + dt * ap.ki_hdot * vscale * hdot_err, alpha)
    # phase logic
    timer = st.timer + dt
    nxt = jnp.select(
        [ph == 0, ph == 1, ph == 2, ph == 3, ph == 4, ph == 5, ph == 6, ph == 7],
        [(vel >= mission.catapult_speed_m_s + 15.0) & (H > 30.0),
         H >= alts[0] - mission.capture_m,
         timer >= mission.hold_s,
         H <= alts[1] + mission.capture_m,
         timer >= mission.hold_s,
         H >= alts[2] - mission.capture_m,
         timer >= mission.hold_s,
         H <= mission.approach_height_m],
        False,
    )
    phase = jnp.where(nxt & ~st.landed, ph + 1, ph)
    timer = jnp.where(nxt, 0.0, timer)
    # the hold loop starts from the current angle of attack (level flight) -- bumpless
    theta_bias = jnp.where(nxt, alpha, theta_bias)
    new = APState(
        phase, timer, int_theta, theta_bias, jnp.where(nxt, 0.0, int_speed), theta_cmd, st.landed, st.touchdown
    )
    return elevator, thrust, new, theta_cmd, v_cmd


class MissionResult(eqx.Module):
    """Time histories (one row per step) and per-leg hold errors of a mission."""

    t: Any
    rb: Any  # (T, 6) X, H, u, w, theta, q
    airspeed: Any
    alpha: Any
    load_factor: Any
    wing_lift: Any
    wing_drag: Any
    wing_moment: Any
    tip_z: Any
    tip_twist: Any
    root_moment: Any
    elevator: Any
    thrust: Any
    phase: Any
    timer: Any
    iterations: Any
    table_saturated: Any
    converged: Any
    landed: Any
    touchdown: Any
    crashed: Any
    catapult_static_residual: Any = None  # residual of the static aeroelastic start on the rail (modal force)
    catapult_static_converged: Any = None
    qw: Any = None  # (T, l) wing modal coordinates (zero columns for the rigid wing)
    dof_force: Any = None  # (T, n_dof) loads at the ROM DOFs (N; aero + inertia relief)


def fly_mission(sys: FlightSystem, mission: Mission | None = None, autopilot: Autopilot | None = None,
                dt: float = 0.01, duration: float | None = None, *,
                solver: "str | itg.AbstractPartitionedSolver" = "cacciola_muscolino",
                adjoint: itg.AbstractAdjoint | None = None) -> MissionResult:
    """Fly the 9-step mission with the coupled aircraft (jit + lax.scan).

    ``solver``: the step (:meth:`FlightSystem.partitioned_solver`; the chord Newton's Jacobian is refreshed
    every 25 steps); ``adjoint``: how reverse mode differentiates the flight (:func:`integrators.integrate_partitioned`;
    None: no derivatives through the coupling solve).
    """
    mission = Mission() if mission is None else mission
    autopilot = Autopilot() if autopilot is None else autopilot
    if not dt > 0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    duration = mission.duration_estimate() if duration is None else duration
    n_steps = int(np.ceil(duration / dt))
    step = sys.partitioned_solver(solver, jacobian_every=25)
    edge = sys.tables.table.edge
    if edge[0] != "error":
        return _fly(sys, mission, autopilot, jnp.asarray(dt), n_steps, step, adjoint)
    # table_q_policy "error": an eqx.error_if inside the compiled scan could only say "outside the range"; fly
    # with the q axis clamped instead and refuse the result, naming where the mission left the range
    flown = eqx.tree_at(lambda s: s.tables, sys, sys.tables.with_edge(("clamp",) + tuple(edge[1:])))
    res = _fly(flown, mission, autopilot, jnp.asarray(dt), n_steps, step, adjoint)
    _refuse_beyond_table_q(res, sys.tables)
    return res


class TableRangeError(RuntimeError):
    """The mission left the aero tables' dynamic-pressure range under the ``"error"`` policy."""


def _refuse_beyond_table_q(res: MissionResult, tables: AeroTables) -> None:
    """Raise :class:`TableRangeError` at the first step (up to touchdown) whose dynamic pressure leaves the table."""
    from .aero import PSF_PA

    t = np.asarray(res.t)
    alive = t <= (float(np.asarray(res.touchdown)[0]) if bool(np.asarray(res.landed)) else t[-1])
    v = np.asarray(res.airspeed)
    h = np.asarray(res.rb)[:, 1]
    q_psf = 0.5 * np.asarray(isa_density(h)) * v**2 / PSF_PA
    lo, hi = tables.table.ranges[0]
    bad = np.flatnonzero(alive & ((q_psf < lo) | (q_psf > hi) | ~np.isfinite(q_psf)))
    if bad.size == 0:
        return
    k = int(bad[0])
    ph = int(np.asarray(res.phase)[k])
    raise TableRangeError(
        f"the mission left the aero tables' dynamic-pressure range {lo:g}..{hi:g} psf (table_q_policy 'error') "
        f"at t = {t[k]:.2f} s in leg {ph + 1} of 9 ({PHASES[ph]}): q = {q_psf[k]:.1f} psf at {v[k]:.1f} m/s, "
        f"{h[k]:.0f} m; {int(bad.size)} steps beyond it in all, peak {np.nanmax(q_psf[alive]):.1f} psf. Use "
        "table_q_policy 'clamp' or 'extrapolate' to fly on (the envelope then reports the steps beyond the range)")


def _fly_impl(sys, mission, ap, dt, n_steps, solver, adjoint):
    th0 = jnp.radians(mission.takeoff_pitch_deg)
    v0 = mission.catapult_speed_m_s
    # catapult release at the rail height, pitch 7 deg, 4 deg angle of attack (rail set-up)
    a0 = jnp.radians(4.0)
    rb0 = jnp.stack([0.0, mission.catapult_height_m, v0 * jnp.cos(a0), -v0 * jnp.sin(a0), th0, 0.0])
    # the wing leaves the rail in static equilibrium with its aerodynamic load
    thrust0 = sys.aircraft.thrust_max_n
    start = static_aeroelastic_solution(sys, rb0, 0.0, thrust0)
    sol = itg.integrate_partitioned(sys, solver, state0=flight_start(sys, rb0, start.q, ControlInputs(0.0, thrust0)),
                                    dt=dt, n_steps=n_steps, controller=MissionController(sys, mission, ap),
                                    adjoint=adjoint)
    rec, ap_end = sol.records, sol.controller_state
    return MissionResult(
        t=sol.ts, rb=rec.rb, airspeed=rec.airspeed, alpha=rec.alpha, load_factor=rec.load_factor,
        wing_lift=rec.wing_lift, wing_drag=rec.wing_drag, wing_moment=rec.wing_moment, tip_z=rec.tip_z,
        tip_twist=rec.tip_twist, root_moment=rec.root_moment, elevator=rec.elevator, thrust=rec.thrust,
        phase=sol.controller_states.phase, timer=sol.controller_states.timer, iterations=sol.iterations,
        table_saturated=rec.table_saturated & ~sol.frozen, converged=sol.converged, landed=ap_end.landed,
        touchdown=ap_end.touchdown, crashed=sol.frozen[-1] & ~ap_end.landed,  # frozen without landing: a crash
        catapult_static_residual=start.residual, catapult_static_converged=start.converged, qw=rec.qw,
        dof_force=rec.dof_force)


_fly = eqx.filter_jit(_fly_impl)


def hold_errors(res: MissionResult, mission: Mission) -> dict:
    """Max |altitude - target| and |speed - target| over each hold leg after ``settle_s``."""
    phase = np.asarray(res.phase)
    timer = np.asarray(res.timer)
    H = np.asarray(res.rb)[:, 1]
    V = np.asarray(res.airspeed)
    out = {}
    for leg, (ph, h_ref, v_ref) in enumerate(zip((2, 4, 6), mission.altitudes_m, mission.speeds_m_s)):
        m = (phase == ph) & (timer >= mission.settle_s)
        if not m.any():
            out[f"leg{leg + 1}"] = {"altitude_m": h_ref, "speed_m_s": v_ref, "reached": False,
                                    "altitude_error_m": float("inf"), "speed_error_m_s": float("inf")}
            continue
        out[f"leg{leg + 1}"] = {"altitude_m": h_ref, "speed_m_s": v_ref, "reached": True,
                                "altitude_error_m": float(np.max(np.abs(H[m] - h_ref))),
                                "speed_error_m_s": float(np.max(np.abs(V[m] - v_ref)))}
    return out


def mission_envelope(res: MissionResult, mission: Mission, tables: AeroTables | None = None,
                     max_speed_m_s: float | None = None) -> dict:
    """Where a flown mission leaves the aircraft's published envelope and the aero tables' range.

    ``max_speed_m_s``: the published maximum speed (default: seed 001, 370 km/h). Hold legs whose target
    speed exceeds it are listed (the papers' 9-step profile is flown as printed and flagged, not changed);
    the flown airspeed and the dynamic pressure (0.5 rho(H) V^2, the tables' axis) are compared with it and
    with the table's q range, whose edge policy is reported with the count of steps beyond it; so are the steps
    where a strip's converged angle of attack left the table's alpha axis (``MissionResult.table_saturated``).
    """
    from ._data import seed_data
    from .aero import PSF_PA

    if max_speed_m_s is None:
        max_speed_m_s = float(seed_data("composite_wing")["aircraft"]["max_speed_km_h"]) / 3.6
    t = np.asarray(res.t)
    alive = t <= (float(np.asarray(res.touchdown)[0]) if bool(np.asarray(res.landed)) else t[-1])
    # a mission whose coupling failed carries NaN states from there on: the envelope is the part flown
    alive &= np.isfinite(np.asarray(res.airspeed)) & np.isfinite(np.asarray(res.rb)[:, 1])
    v = np.asarray(res.airspeed)[alive]
    h = np.asarray(res.rb)[alive, 1]
    q_psf = 0.5 * np.asarray(isa_density(h)) * v**2 / PSF_PA
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    legs = [{"leg": f"leg{k + 1}", "phase": PHASES[ph], "speed_m_s": float(vt), "altitude_m": float(ht)}
            for k, (ph, ht, vt) in enumerate(zip((2, 4, 6), mission.altitudes_m, mission.speeds_m_s))
            if vt > max_speed_m_s]
    out = {"published_max_speed_m_s": float(max_speed_m_s),
           "legs_beyond_published_max_speed": legs,
           "max_airspeed_m_s": float(v.max()) if v.size else None,
           "time_above_published_max_speed_s": float(np.sum(v > max_speed_m_s) * dt),
           "max_dynamic_pressure_psf": float(q_psf.max()) if q_psf.size else None}
    if tables is not None:
        lo, hi = tables.table.ranges[0]
        outside = (q_psf < lo) | (q_psf > hi)
        out.update({"table_q_range_psf": [lo, hi], "table_q_policy": tables.table.edge[0],
                    "steps_beyond_table_q": int(outside.sum()), "time_beyond_table_q_s": float(outside.sum() * dt)})
        # strips whose converged angle of attack (with twist and bending slope) left the table's alpha axis
        a_lo, a_hi = tables.table.ranges[1]
        saturated = np.asarray(res.table_saturated, bool)[alive]
        out.update({"table_alpha_range_deg": [a_lo, a_hi], "table_alpha_policy": tables.table.edge[1],
                    "steps_with_strips_beyond_table_alpha": int(saturated.sum()),
                    "time_with_strips_beyond_table_alpha_s": float(saturated.sum() * dt)})
    return out
