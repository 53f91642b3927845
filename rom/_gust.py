"""Discrete 1-cosine gust encounters of the flexible UAV in level flight, batched.

Gust shape and design gust velocity (EASA CS-25.341(a), "discrete gust design
criteria"; CS-23.341 (Amdt. 5+) refers to the same 1-cosine form):

    U(s) = U_ds / 2 * (1 - cos(pi s / H))   for 0 <= s <= 2H, else 0
    U_ds = U_ref * F_g * (H / 107)^(1/6)     (H, the gust gradient, 9 m .. 107 m)

s: distance penetrated into the gust (m).  U_ref, the reference gust velocity
in EAS, falls linearly from 17.07 m/s at sea level to 13.41 m/s at 4572 m
(15 000 ft) and then to 6.36 m/s at 18 288 m (60 000 ft) (CS-25.341(a)(5)(i)).
F_g, the flight profile alleviation factor, is F_g = 0.5 (F_gz + F_gm) with
F_gz = 1 - Z_mo / 76 200 m and F_gm = sqrt(R2 tan(pi R1 / 4)),
R1 = MLW / MTOW, R2 = MZFW / MTOW (CS-25.341(a)(6)); at sea level F_g grows to 1
at Z_mo.  Stand-in UAV data: R1 = 1, R2 = 0.85, Z_mo = 3000 m (the seed gives
none).  U_ds is converted from EAS to TAS at the flight altitude.

Each case: trim for steady level flight (flexible wing, static aeroelastic
deflection included), then fly stick-fixed through the gust with the coupled
step of :mod:`rom._aircraft` (:func:`integrators.integrate_partitioned`); gust penetration (the tail meets the gust
later than the wing) is modelled.  Per case: peak wingtip deflection, peak
wing-root bending moment (force summation, aero + inertia) and load factor,
and the coupling diagnostics.  ``gust_sweep`` runs a whole grid of
(gradient length, amplitude, speed) in one ``vmap``; everything is
differentiable w.r.t. the wing ROM (implicit-function derivatives through the
trim and every coupled step).
"""

from __future__ import annotations

import dataclasses
import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer

import integrators as itg

from ._aircraft import Aircraft, ControlInputs, FlightSystem, flight_start, flight_system, isa_density, trim
from ._model import ModalROM

RHO0 = 1.225
H_REF_M = 106.68  # 350 ft
GUST_LENGTHS_M = (9.0, 107.0)


def reference_gust_velocity_eas(altitude_m):
    """U_ref (m/s EAS) of CS-25.341(a)(5)(i), linear in altitude between the tabulated points."""
    return jnp.interp(
        jnp.asarray(altitude_m, float), jnp.array([0.0, 4572.0, 18288.0]), jnp.array([17.07, 13.41, 6.36])
    )


def flight_profile_alleviation(r1: float = 1.0, r2: float = 0.85, z_mo_m: float = 3000.0) -> float:
    """F_g = 0.5 (F_gz + F_gm), CS-25.341(a)(6) (at the flight altitude it is raised linearly to 1 at Z_mo; not used)."""
    f_gz = 1.0 - z_mo_m / 76200.0
    f_gm = float(np.sqrt(r2 * np.tan(np.pi * r1 / 4.0)))
    return 0.5 * (f_gz + f_gm)


def design_gust_velocity(gradient_length_m, altitude_m, alleviation: float | None = None):
    """U_ds = U_ref F_g (H / 107 m)^(1/6), returned in TAS (m/s) at ``altitude_m``."""
    fg = flight_profile_alleviation() if alleviation is None else alleviation
    u_eas = reference_gust_velocity_eas(altitude_m) * fg * (jnp.asarray(gradient_length_m) / H_REF_M) ** (1.0 / 6.0)
    return u_eas * jnp.sqrt(RHO0 / isa_density(altitude_m))


class OneMinusCosineGust(eqx.Module):
    """Frozen vertical gust field U(x) = U/2 (1 - cos(pi (x - x0) / H)) on x0 <= x <= x0 + 2H (up positive)."""

    x_start: jax.Array
    length: jax.Array
    amplitude: jax.Array

    def vertical_velocity(self, x):
        s = x - self.x_start
        inside = (s >= 0.0) & (s <= 2.0 * self.length)
        return jnp.where(inside, 0.5 * self.amplitude * (1.0 - jnp.cos(jnp.pi * s / self.length)), 0.0)


class GustCase(eqx.Module):
    """One encounter: gradient length H (m), amplitude factor on U_ds (1 = design gust), airspeed (m/s)."""

    gradient_length_m: jax.Array
    amplitude: jax.Array
    speed_m_s: jax.Array


class GustSetup(eqx.Module):
    """Everything but the wing and the case: aircraft, altitude, step, horizon (static)."""

    altitude_m: float = 1000.0
    dt: float = 0.005
    lead_s: float = 0.1
    tail_s: float = 0.6
    duration_s: float = eqx.field(static=True, default=2.0)
    alleviation: float = eqx.field(static=True, default=None)
    aircraft: Aircraft = Aircraft()


def encounter_duration(lengths, speeds, setup: GustSetup) -> float:
    """Time that covers the longest encounter: lead-in + 2H/V + tail, the tail surface included."""
    lengths, speeds = np.asarray(lengths, float), np.asarray(speeds, float)
    arm = abs(setup.aircraft.x_tail_m)
    return float(setup.lead_s + np.max((2.0 * lengths[..., None] + arm) / speeds[None, ...]) + setup.tail_s)


def _check_case(case: GustCase):
    for name, lo, v in (("speed_m_s", 0.0, case.speed_m_s), ("gradient_length_m", 0.0, case.gradient_length_m)):
        if not isinstance(v, Tracer) and not bool(np.all(np.asarray(v) > lo)):
            raise ValueError(f"GustCase.{name} must be > 0, got {np.asarray(v)}")
    if not isinstance(case.amplitude, Tracer) and not bool(np.all(np.isfinite(np.asarray(case.amplitude)))):
        raise ValueError("GustCase.amplitude must be finite")


def gust_response(wing: ModalROM | None, case: GustCase, setup: GustSetup | None = None, *, rigid: bool = False,
                  system: FlightSystem | None = None, differentiable: bool = True,
                  solver: "str | itg.AbstractPartitionedSolver" = "cacciola_muscolino",
                  adjoint: itg.AbstractAdjoint | None = None):
    """Time histories of one encounter: dict of arrays (t, tip_z, root_moment, load_factor, ...).

    ``differentiable=False`` skips the implicit-function corrections (same
    values within the coupling tolerance, smaller program) when no
    derivatives are needed.  ``solver``: the step (:meth:`FlightSystem.partitioned_solver`, a fresh coupling
    Jacobian every step); ``adjoint``: how reverse mode differentiates the encounter (default
    ``CheckpointAdjoint(checkpoint=False)``; ``DiscreteAdjoint()`` keeps O(sqrt(steps)) states).
    """
    if adjoint is not None and not differentiable:
        raise ValueError("adjoint= differentiates the encounter: it needs differentiable=True")
    setup = GustSetup() if setup is None else setup
    _check_case(case)
    speed = jnp.asarray(case.speed_m_s, jnp.float64)
    length = jnp.asarray(case.gradient_length_m, jnp.float64)
    amp = jnp.asarray(case.amplitude, jnp.float64) * design_gust_velocity(length, setup.altitude_m, setup.alleviation)
    if system is None:
        system = flight_system(wing, rigid=rigid, aircraft=setup.aircraft)
    sys0 = system
    tr = trim(sys0, speed, setup.altitude_m)
    gust = OneMinusCosineGust(speed * setup.lead_s, length, amp)
    sys = eqx.tree_at(lambda s: s.gust, sys0, gust, is_leaf=lambda x: x is None)
    controls = ControlInputs(tr.elevator, tr.thrust)
    n_steps = int(np.ceil(setup.duration_s / setup.dt))
    # a fresh Jacobian of the coupling every step: a sharp gust can take the wing into stall within a few
    # steps, where the trim Jacobian would stall the chord Newton
    if differentiable and adjoint is None:
        adjoint = itg.CheckpointAdjoint(checkpoint=False)
    sol = itg.integrate_partitioned(
        sys, sys.partitioned_solver(solver, jacobian_every=1), state0=flight_start(sys, tr.rb, tr.qw, controls),
        dt=jnp.asarray(setup.dt), n_steps=n_steps, controller=itg.ConstantController(controls), adjoint=adjoint)
    r = sol.records
    rec = dict(tip_z=r.tip_z, tip_twist=r.tip_twist, root_moment=r.root_moment, load_factor=r.load_factor,
               wing_lift=r.wing_lift, alpha=r.alpha, iterations=sol.iterations, converged=sol.converged, q=r.qw,
               dof_force=r.dof_force, t=sol.ts)
    rec["trim_tip_z"] = sys.tip_deflection(tr.qw)
    rec["trim_root_moment"] = sys.root_bending_moment(tr.loads, tr.qw, jnp.zeros_like(tr.qw))
    rec["trim_converged"] = tr.converged
    rec["gust_velocity_m_s"] = amp
    return rec


def gust_peak_outputs(wing: ModalROM | None, case: GustCase, setup: GustSetup | None = None, *, rigid: bool = False,
                      differentiable: bool = True, solver: "str | itg.AbstractPartitionedSolver" = "cacciola_muscolino",
                      adjoint: itg.AbstractAdjoint | None = None) -> dict:
    """Peak outputs of one encounter (scalars; vmap/grad-able over ``wing`` and ``case``).

    Keys: ``max_tip_deflection_m`` (peak upward tip displacement), ``tip_increment_m``
    (peak minus trim), ``max_root_moment_nm``, ``root_moment_increment_nm``,
    ``max_load_factor``, ``min_load_factor``, ``max_tip_twist_rad`` / ``min_tip_twist_rad`` (outermost strip,
    nose-up), ``max_coupling_iterations``,
    ``converged`` (every step and the trim), ``gust_velocity_m_s`` (U_ds * amplitude, TAS); for
    :func:`rom.gust_validity`: ``q_max``/``q_min`` (l,) modal extremes, ``dof_force_max``/``dof_force_min``
    (n_dof,) load extremes at the ROM DOFs and ``dof_force_at_peak`` (the loads at the peak load factor).
    ``solver``, ``adjoint``: as for :func:`gust_response`.
    """
    r = gust_response(wing, case, setup, rigid=rigid, differentiable=differentiable, solver=solver, adjoint=adjoint)
    tip = jnp.max(r["tip_z"])
    mom = jnp.max(r["root_moment"])
    return {
        "max_tip_deflection_m": tip,
        "tip_increment_m": tip - r["trim_tip_z"],
        "max_root_moment_nm": mom,
        "root_moment_increment_nm": mom - r["trim_root_moment"],
        "max_load_factor": jnp.max(r["load_factor"]),
        "min_load_factor": jnp.min(r["load_factor"]),
        # elastic twist of the outermost strip (rad, nose-up; zero without twist rows)
        "max_tip_twist_rad": jnp.max(r["tip_twist"]),
        "min_tip_twist_rad": jnp.min(r["tip_twist"]),
        "max_coupling_iterations": jnp.max(r["iterations"]),
        "converged": jnp.all(r["converged"]) & r["trim_converged"],
        "gust_velocity_m_s": r["gust_velocity_m_s"],
        # for the validity verdict (rom.gust_validity): modal and DOF-load extremes, the load at peak n_z
        "q_max": jnp.max(r["q"], axis=0),
        "q_min": jnp.min(r["q"], axis=0),
        "dof_force_max": jnp.max(r["dof_force"], axis=0),
        "dof_force_min": jnp.min(r["dof_force"], axis=0),
        "dof_force_at_peak": r["dof_force"][jnp.argmax(r["load_factor"])],
    }


def gust_cases(lengths, amplitudes, speeds) -> GustCase:
    """The full grid (lengths x amplitudes x speeds) as one batched :class:`GustCase` (length-major)."""
    grid = np.array(list(itertools.product(np.ravel(lengths), np.ravel(amplitudes), np.ravel(speeds))), float)
    if grid.size == 0:
        raise ValueError("lengths, amplitudes and speeds must each have at least one value")
    if np.any(grid[:, 2] <= 0):
        raise ValueError(f"speeds must be positive (m/s), got {np.unique(grid[:, 2])}")
    if np.any(grid[:, 0] <= 0):
        raise ValueError(f"gradient lengths must be positive (m), got {np.unique(grid[:, 0])}")
    return GustCase(jnp.asarray(grid[:, 0]), jnp.asarray(grid[:, 1]), jnp.asarray(grid[:, 2]))


def gust_sweep(wing: ModalROM | None, lengths, amplitudes, speeds, setup: GustSetup | None = None, *,
               rigid: bool = False, solver: "str | itg.AbstractPartitionedSolver" = "cacciola_muscolino") -> dict:
    """All cases of the grid in one ``jax.vmap`` (one compiled program); dict of (n_cases,) arrays + the grid.

    ``solver``: as for :func:`gust_response`."""
    setup = GustSetup() if setup is None else setup
    cases = gust_cases(lengths, amplitudes, speeds)
    setup = dataclasses.replace(
        setup, duration_s=encounter_duration(np.unique(cases.gradient_length_m), np.unique(cases.speed_m_s), setup)
    )
    out = _sweep(wing, cases, setup, rigid, solver)
    out = {k: np.asarray(v) for k, v in out.items()}
    out["gradient_length_m"] = np.asarray(cases.gradient_length_m)
    out["amplitude"] = np.asarray(cases.amplitude)
    out["speed_m_s"] = np.asarray(cases.speed_m_s)
    return out


@eqx.filter_jit
def _sweep(wing, cases, setup, rigid, solver):
    return jax.vmap(lambda c: gust_peak_outputs(wing, c, setup, rigid=rigid, differentiable=False,
                                                solver=solver))(cases)
