"""The papers' comparison of wing models and the validity verdicts of flight and gust runs (issue 21, points 2, 4).

:func:`rigid_vs_flexible` puts the rigid (jig-shape) wing, the linear-flexible wing (the ROM with its
polynomial terms set to zero) and the nonlinear-flexible wing (the ROM as identified) side by side:

* **trim** (steady level flight, 1 g) at a few airspeeds: angle of attack, elevator, thrust, half-wing
  lift, tip deflection and wing-root bending moment of each variant (:func:`rom.trim`: the flexible
  variants include the static aeroelastic deflection);
* **lift at a fixed angle of attack**: each flexible wing in static aeroelastic equilibrium at the rigid
  wing's trim state (:func:`rom.static_aeroelastic_solution`), its half-wing lift against the rigid one;
* **the mission** (optional, from :func:`rom.fly_mission` results): altitude and speed hold errors,
  largest lift, tip deflection and root moment of each variant.

:func:`mission_validity` and :func:`gust_validity` judge a mission or a gust sweep of an identified wing
ROM against its identified range with :func:`rom.validity_verdict` (largest modal amplitudes and area
loads over the tested ones, static equilibria along the largest load), plus the tip deflection and the
half-wing load against the static test's largest.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._aircraft import G0, flight_system, hold_errors, static_aeroelastic_solution, trim
from ._model import ModalROM
from ._validity import validity_verdict

VARIANTS = ("rigid", "linear", "nonlinear")
"""Keys of :func:`rigid_vs_flexible`: rigid wing, linear-flexible wing ROM, nonlinear-flexible wing ROM."""


def linear_same_structure(wing: ModalROM) -> ModalROM:
    """``wing`` with its quadratic/cubic coefficients set to zero (same pytree structure, so it shares the
    nonlinear ROM's compiled programs): the linear-flexible wing."""
    zeros = lambda a: None if a is None else jnp.zeros_like(a)  # noqa: E731
    return ModalROM(wing.omega, wing.zeta, wing.phi, wing.dofs, zeros(wing.quadratic), zeros(wing.cubic),
                    meta=wing.meta)


@eqx.filter_jit
def _trims(sys, speeds, altitude):
    def one(v):
        tr = trim(sys, v, altitude)
        zero = jnp.zeros_like(tr.qw)
        return {"alpha_deg": jnp.degrees(tr.alpha), "elevator_deg": jnp.degrees(tr.elevator), "thrust_n": tr.thrust,
                "wing_lift_n": tr.loads.wing_lift, "tip_deflection_mm": 1e3 * sys.tip_deflection(tr.qw),
                "root_moment_nm": sys.root_bending_moment(tr.loads, tr.qw, zero),
                "residual_accel_g": tr.residual_accel_g, "converged": tr.converged,
                "load_factor": tr.loads.load_factor, "dof_force_n": tr.loads.dof_force,
                "rb": tr.rb, "elevator": tr.elevator, "thrust": tr.thrust, "qw": tr.qw,
                "modal_load": tr.loads.modal_load}

    return jax.vmap(one)(speeds)


@eqx.filter_jit
def _lift_at_fixed_state(sys, rbs, elevators, thrusts):
    def one(rb, elev, thr):
        st = static_aeroelastic_solution(sys, rb, elev, thr)
        ld = sys.loads(rb, st.q, jnp.zeros_like(st.q), elev, thr)
        return {"wing_lift_n": ld.wing_lift, "tip_deflection_mm": 1e3 * sys.tip_deflection(st.q),
                "converged": st.converged, "residual": st.residual}

    return jax.vmap(one)(rbs, elevators, thrusts)


def _mission_row(res, mission) -> dict:
    holds = hold_errors(res, mission)
    t = np.asarray(res.t)
    alive = t <= (float(np.asarray(res.touchdown)[0]) if bool(np.asarray(res.landed)) else t[-1])
    fin = lambda x: float(x) if np.isfinite(x) else None  # noqa: E731
    return {"altitude_hold_error_m": fin(max(v["altitude_error_m"] for v in holds.values())),
            "speed_hold_error_m_s": fin(max(v["speed_error_m_s"] for v in holds.values())),
            "max_lift_n": float(np.max(np.asarray(res.wing_lift)[alive])),
            "max_tip_deflection_mm": float(1e3 * np.max(np.abs(np.asarray(res.tip_z)[alive]))),
            "max_root_moment_nm": float(np.max(np.asarray(res.root_moment)[alive])),
            "landed": bool(np.asarray(res.landed)), "coupling_converged_every_step": bool(np.all(res.converged))}


def rigid_vs_flexible(wing: ModalROM | None = None, speeds=(50.0, 70.0, 100.0), altitude_m: float = 1000.0, *,
                      missions: dict | None = None, mission=None, system_kwargs: dict | None = None) -> dict:
    """Rigid vs linear-flexible vs nonlinear-flexible wing (module docstring); a JSON-able dict.

    ``wing``: the wing ROM (default: the stand-in of :func:`rom.flight_system`); ``speeds`` (m/s) and
    ``altitude_m``: the trim points; ``missions``: optional {"rigid"|"linear"|"nonlinear": MissionResult}
    flown with ``mission`` (a :class:`rom.Mission`); ``system_kwargs``: passed to :func:`rom.flight_system`.

    Returns {"speeds_m_s", "altitude_m", "trim": {variant: {quantity: [per speed]}},
    "fixed_alpha": {variant: {"wing_lift_n", "lift_ratio_to_rigid", "tip_deflection_mm", "converged"}},
    "flexible_minus_rigid": {"trim_alpha_deg": {variant: [..]}, "lift_change_at_fixed_alpha_percent": ...},
    "mission": {variant: {...}} or None, "all_converged"}.
    """
    kw = dict(system_kwargs or {})
    speeds_a = np.atleast_1d(np.asarray(speeds, float))
    if speeds_a.size == 0 or not np.all(speeds_a > 0):
        raise ValueError(f"speeds must be positive airspeeds in m/s, got {list(speeds_a)}")
    nl_sys = flight_system(wing, **kw)
    wing = nl_sys.wing
    assert wing is not None  # flight_system keeps the wing unless rigid=True
    systems = {"rigid": flight_system(wing, rigid=True, **kw), "linear": flight_system(linear_same_structure(wing), **kw),
               "nonlinear": nl_sys}
    v = jnp.asarray(speeds_a)
    raw = {k: jax.tree.map(np.asarray, _trims(s, v, jnp.asarray(float(altitude_m)))) for k, s in systems.items()}
    shown = ("alpha_deg", "elevator_deg", "thrust_n", "wing_lift_n", "tip_deflection_mm", "root_moment_nm",
             "residual_accel_g", "load_factor", "dof_force_n")
    out_trim = {k: {q: r[q].tolist() for q in shown} | {"converged": r["converged"].tolist()} for k, r in raw.items()}
    rg = raw["rigid"]
    fixed = {"rigid": {"wing_lift_n": rg["wing_lift_n"].tolist(), "lift_ratio_to_rigid": [1.0] * speeds_a.size,
                       "tip_deflection_mm": [0.0] * speeds_a.size, "converged": [True] * speeds_a.size}}
    for k in ("linear", "nonlinear"):
        r = jax.tree.map(np.asarray, _lift_at_fixed_state(systems[k], jnp.asarray(rg["rb"]),
                                                          jnp.asarray(rg["elevator"]), jnp.asarray(rg["thrust"])))
        fixed[k] = {"wing_lift_n": r["wing_lift_n"].tolist(),
                    "lift_ratio_to_rigid": (r["wing_lift_n"] / rg["wing_lift_n"]).tolist(),
                    "tip_deflection_mm": r["tip_deflection_mm"].tolist(), "converged": r["converged"].tolist()}
    diff = {
        "trim_alpha_deg": {k: (raw[k]["alpha_deg"] - rg["alpha_deg"]).tolist() for k in ("linear", "nonlinear")},
        "trim_root_moment_percent": {k: (100 * (raw[k]["root_moment_nm"] / rg["root_moment_nm"] - 1)).tolist()
                                     for k in ("linear", "nonlinear")},
        "lift_change_at_fixed_alpha_percent": {k: (100 * (np.asarray(fixed[k]["lift_ratio_to_rigid"]) - 1)).tolist()
                                               for k in ("linear", "nonlinear")},
        "nonlinear_minus_linear_trim_tip_mm": (raw["nonlinear"]["tip_deflection_mm"]
                                               - raw["linear"]["tip_deflection_mm"]).tolist(),
    }
    missions_out = None
    if missions:
        if mission is None:
            raise ValueError("missions given without the rom.Mission they were flown with (mission=...)")
        bad = set(missions) - set(VARIANTS)
        if bad:
            raise ValueError(f"missions must be keyed by {VARIANTS}, got {sorted(bad)}")
        missions_out = {k: _mission_row(missions[k], mission) for k in VARIANTS if k in missions}
    conv = all(all(r["converged"].tolist()) for r in raw.values()) and all(
        all(f["converged"]) for f in fixed.values())
    return {"speeds_m_s": speeds_a.tolist(), "altitude_m": float(altitude_m), "load_factor": 1.0,
            "half_wing_weight_share_n": float(nl_sys.aircraft.mass_kg * G0 / 2),
            "trim": out_trim, "fixed_alpha": fixed, "flexible_minus_rigid": diff, "mission": missions_out,
            "all_converged": bool(conv),
            "variants": {"rigid": "jig-shape wing, no elastic deflection",
                         "linear": "wing ROM with its polynomial (quadratic/cubic) terms set to zero",
                         "nonlinear": "wing ROM as identified (quadratic/cubic modal stiffness)"},
            "fixed_alpha_note": "each flexible wing in static aeroelastic equilibrium at the rigid wing's trim state"}


# ----------------------------------------------------------------------------- validity verdicts
def _table_total(validity: dict) -> float | None:
    loads = validity.get("load_max") or {}
    return float(sum(loads.values())) if loads else None


def _verdict(wing: ModalROM, q_rows, force_rows, peak_force, tip_max_m, extra: dict, n_path: int = 21,
             tip_min_m=None) -> dict:
    """validity_verdict + tip deflection (largest upward, and downward when given) and half-wing load over the
    static test's largest."""
    validity = wing.meta.get("validity") or {}
    path = None
    if peak_force is not None and np.all(np.isfinite(peak_force)):
        path = np.linspace(0.0, 1.0, n_path)[1:, None] * np.asarray(peak_force, float)[None, :]
    out = validity_verdict(wing, q_rows, forces=force_rows, load_path=path)
    tip_tested = (validity.get("y_max") or {}).get("tip:z")
    total = _table_total(validity)
    out["max_tip_deflection_mm"] = float(1e3 * tip_max_m)
    out["tested_tip_deflection_mm"] = None if tip_tested is None else float(1e3 * tip_tested)
    out["tip_deflection_ratio"] = (None if not tip_tested else float(tip_max_m / tip_tested))
    out["min_tip_deflection_mm"] = None if tip_min_m is None else float(1e3 * tip_min_m)
    if tip_min_m is not None and tip_tested and tip_min_m < -1e-3 * abs(tip_tested):
        # the static test only loaded the wing upward: a downward tip is on the untested side of zero
        out["messages"] = list(out["messages"]) + [
            f"the tip goes down to {1e3 * tip_min_m:.1f} mm, on the side of zero the static test never loaded"]
        if out["verdict"] == "inside":
            out["verdict"] = "extrapolated"
    peak_total = None if peak_force is None else float(np.sum(peak_force))
    out["peak_area_load_n"] = peak_total
    out["tested_area_load_n"] = total
    out["area_load_ratio"] = None if not total or peak_total is None else float(peak_total / total)
    out.update(extra)
    if not validity:
        out["verdict"] = "unknown"
        out["messages"] = ["the wing ROM records no identified range (meta['validity']): nothing to compare"] + list(
            out["messages"])
    return out


def mission_validity(wing: ModalROM, res) -> dict:
    """Validity verdict of a flown mission (a :class:`rom.MissionResult` of a flexible wing, unbatched).

    Judged: the modal history (steps up to touchdown), the area loads at the ROM DOFs, the static load path
    from zero to the load of the step with the largest half-wing lift, the tip deflection and the largest
    load factor."""
    if res.qw is None or res.dof_force is None:
        raise ValueError("mission_validity needs a MissionResult of a flexible wing (qw and dof_force recorded)")
    t = np.asarray(res.t)
    alive = t <= (float(np.asarray(res.touchdown)[0]) if bool(np.asarray(res.landed)) else t[-1])
    q = np.asarray(res.qw)[alive]
    f = np.asarray(res.dof_force)[alive]
    lift = np.asarray(res.wing_lift)[alive]
    k = int(np.argmax(np.where(np.isfinite(lift), lift, -np.inf)))
    tip = np.asarray(res.tip_z)[alive]
    n = np.asarray(res.load_factor)[alive]
    return _verdict(wing, q, f, f[k], float(np.nanmax(tip)),
                    {"max_load_factor": float(np.nanmax(n)), "time_of_peak_lift_s": float(t[alive][k])},
                    tip_min_m=float(np.nanmin(tip)))


def gust_validity(wing: ModalROM, sweep: dict) -> dict:
    """Validity verdict of a gust sweep (the dict of :func:`rom.gust_sweep`): the per-case modal extremes
    (``q_max``, ``q_min``) and area-load extremes, the static load path to the load at the critical case's
    peak load factor, the largest tip deflection and load factor over the converged cases."""
    for key in ("q_max", "q_min", "dof_force_max", "dof_force_min", "dof_force_at_peak"):
        if key not in sweep:
            raise ValueError(f"gust_validity needs the sweep's {key!r} (rom.gust_sweep output)")
    ok = np.asarray(sweep["converged"], bool)
    if not ok.any():
        raise ValueError("gust_validity: no converged case in the sweep")
    q = np.concatenate([np.asarray(sweep["q_max"])[ok], np.asarray(sweep["q_min"])[ok]])
    f = np.concatenate([np.asarray(sweep["dof_force_max"])[ok], np.asarray(sweep["dof_force_min"])[ok]])
    nmax = np.asarray(sweep["max_load_factor"])[ok]
    k = int(np.argmax(nmax))
    peak = np.asarray(sweep["dof_force_at_peak"])[ok][k]
    return _verdict(wing, q, f, peak, float(np.max(np.asarray(sweep["max_tip_deflection_m"])[ok])),
                    {"max_load_factor": float(nmax[k]), "cases_judged": int(ok.sum())})
