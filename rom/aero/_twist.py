"""Elastic twist of the composite wing from a modal test's leading/trailing-edge sensor pairs.

A test lab without rotation sensors measures twist with pairs of accelerometers across the chord: at
each sensor station the virtual modal test of :mod:`rom.articles._wing` has a sensor at 10 % chord
(odd names p01, p03, ..) and one at 80 % chord (even names p02, p04, ..), at y = 0.25, 0.5, .., 1.5 m.
For a rigid section rotating by the twist theta (nose-up positive, x aft of the elastic axis, z up),
z(x) = z_ea - x theta, so

    theta = (z_LE - z_TE) / (x_TE - x_LE),

exact for a linear mode shape whatever the sensors' height above the axis (an offset point's
vertical motion is u_z - x r_y).  The station twists are carried to the six strip (load-area) centres
of :class:`rom.aero.WingPlanform` by a cubic spline through the stations and the clamped root
(theta(0) = 0), and stored as ``area<i>:ry`` rows (and ``tip:ry`` from the outermost pair), so that a
saved ``modal-rom/1`` file carries them and :func:`rom.aero.strip_model` flies them.
"""

from __future__ import annotations

import numpy as np

from ._strip import N_AREAS, WingPlanform

TWIST_DOFS = tuple(f"area{i}:ry" for i in range(1, N_AREAS + 1))
"""Nose-up twist (rad) at the six load-area (strip) centres."""


def sensor_pair_layout():
    """(stations y (k,) m, chord fractions (LE, TE), sensor DOF names (LE (k,), TE (k,))) of the virtual modal
    test (:mod:`rom.articles._wing`: SENSOR_STATIONS, SENSOR_CHORD)."""
    from ..articles._wing import SENSOR_CHORD, SENSOR_STATIONS

    y = np.asarray(SENSOR_STATIONS, float)
    le = tuple(f"p{2 * k + 1:02d}:z" for k in range(y.size))
    te = tuple(f"p{2 * k + 2:02d}:z" for k in range(y.size))
    return y, tuple(SENSOR_CHORD), (le, te)


def pair_twist(z_le, z_te, x_le, x_te):
    """Nose-up twist (rad) of a rigid section from the vertical motions of two points at chordwise positions
    ``x_le`` < ``x_te`` (m, aft positive): (z_le - z_te) / (x_te - x_le); arrays broadcast."""
    x_le, x_te = np.asarray(x_le, float), np.asarray(x_te, float)
    if np.any(x_te - x_le <= 0):
        raise ValueError("x_te must lie aft of x_le (x_te > x_le) for every sensor pair")
    return (np.asarray(z_le, float) - np.asarray(z_te, float)) / (x_te - x_le)


def station_twist(model, planform: WingPlanform | None = None):
    """(stations y (k,), twist rows (k, l) rad per unit modal coordinate) of ``model`` from its LE/TE pairs.

    ``model``: a :class:`rom.ModalROM` with the sensor DOFs ``p01:z``..``p12:z``; the chord and elastic
    axis come from ``planform`` (default :class:`WingPlanform`)."""
    planform = WingPlanform() if planform is None else planform
    y, (f_le, f_te), (le, te) = sensor_pair_layout()
    missing = [d for d in le + te if d not in model.dofs]
    if missing:
        raise ValueError(f"model lacks the leading/trailing-edge sensor DOFs {missing} (virtual modal test, "
                         f"rom.articles._wing: odd p at {f_le:.0%} chord, even at {f_te:.0%}); it has "
                         f"{list(model.dofs)}")
    phi = np.asarray(model.phi, float)
    c = planform.chord(y)
    x_le, x_te = (f_le - planform.elastic_axis) * c, (f_te - planform.elastic_axis) * c
    z_le = phi[[model.dof_index(d) for d in le]]
    z_te = phi[[model.dof_index(d) for d in te]]
    return y, pair_twist(z_le, z_te, x_le[:, None], x_te[:, None])


def interpolate_twist(y_stations, twist, y_out):
    """Twist rows at ``y_out`` from rows at ``y_stations`` (root clamped: theta(0) = 0), cubic spline
    (not-a-knot) through (0, 0) and the stations; ``y_out`` must lie within [0, max station]."""
    from scipy.interpolate import CubicSpline

    y_stations = np.asarray(y_stations, float)
    y_out = np.asarray(y_out, float)
    if np.any(y_out < 0) or np.any(y_out > y_stations.max() + 1e-12):
        raise ValueError(f"y_out must lie within the clamped root and the last sensor station "
                         f"[0, {y_stations.max()}] m, got {y_out.tolist()}")
    nodes = np.concatenate([[0.0], y_stations])
    rows = np.concatenate([np.zeros((1,) + np.shape(twist)[1:]), np.asarray(twist, float)])
    return CubicSpline(nodes, rows, axis=0, bc_type="not-a-knot")(y_out)


def with_sensor_twist(model, planform: WingPlanform | None = None, keep_sensors: bool = False):
    """``model`` with twist rows ``area1:ry``..``area6:ry`` (strip centres) and ``tip:ry`` (outermost pair)
    measured from its leading/trailing-edge sensor pairs (module docstring); the sensor rows are dropped
    unless ``keep_sensors``.  Existing ``:ry`` rows are replaced.  ``meta["torsion"]`` records how."""
    from .._model import ModalROM

    planform = WingPlanform() if planform is None else planform
    y, twist = station_twist(model, planform)
    if abs(y[-1] - planform.semi_span_m) > 1e-9:
        raise ValueError(f"the outermost sensor pair (y = {y[-1]} m) is not at the tip ({planform.semi_span_m} m)")
    _, centres = planform.stations()
    at_areas = interpolate_twist(y, twist, centres)
    _, _, (le, te) = sensor_pair_layout()
    drop = set(TWIST_DOFS) | {"tip:ry"} | (set() if keep_sensors else set(le + te))
    keep = [k for k, d in enumerate(model.dofs) if d not in drop]
    phi = np.asarray(model.phi, float)
    new_phi = np.vstack([phi[keep], twist[-1:], at_areas])
    dofs = tuple(model.dofs[k] for k in keep) + ("tip:ry",) + TWIST_DOFS
    meta = dict(model.meta)
    meta["torsion"] = {
        "twist_from": "leading/trailing-edge sensor pairs p01..p12 (rom.aero._twist)",
        "formula": "theta = (z_LE - z_TE) / (x_TE - x_LE), nose-up positive, x aft of the elastic axis",
        "elastic_axis": float(planform.elastic_axis),
        "stations_m": y.tolist(),
        "interpolation": "cubic spline (not-a-knot) through the clamped root and the stations, at the strip centres",
    }
    return ModalROM(model.omega, model.zeta, new_phi, dofs, model.quadratic, model.cubic, meta=meta)


def torsion_modes(model, rtol: float = 0.1):
    """0-based indices of the modes of ``model`` (with ``area<i>:ry`` rows) that are mainly twist: the strip
    twist times a quarter chord of the planform's mean chord exceeds the plunge, at the strip with the
    largest motion, and the twist is at least ``rtol`` of the largest twist of any mode."""
    planform = WingPlanform()
    phi = np.asarray(model.phi, float)
    tw = phi[[model.dof_index(d) for d in TWIST_DOFS]]
    pl = phi[[model.dof_index(f"area{i}:z") for i in range(1, N_AREAS + 1)]]
    lever = 0.25 * planform.mean_chord_m
    big = np.max(np.abs(tw))
    out = []
    for r in range(phi.shape[1]):
        t, z = np.max(np.abs(tw[:, r])), np.max(np.abs(pl[:, r]))
        if big > 0 and t >= rtol * big and lever * t > z:
            out.append(r)
    return out


def strip_divergence_pressure(model, tables=None, planform: WingPlanform | None = None, alpha_deg: float = 2.0,
                              iterations: int = 8, rtol: float = 1e-6) -> dict:
    """Static divergence dynamic pressure (Pa) of a wing ROM with the flight's quasi-steady strips.

    The modal aerodynamic stiffness A = d(phi^T f)/dq at the undeformed wing (twist, bending slope; per unit
    dynamic pressure, ``alpha_deg`` rigid angle of attack, zero plunge rate) of :func:`rom.aero.strip_loads`
    with ``tables`` (default: the flight's stand-in tables, clamped at their 200 psf edge); divergence where
    diag(omega^2) - q A is singular: q_D = 1 / the largest positive real eigenvalue of diag(omega^2)^-1 A.
    The tables' slopes depend on q (Reynolds number), so q_D is a fixed point (``iterations``, ``rtol``).
    Returns {"dynamic_pressure_pa" (None if A has no positive real eigenvalue), "sea_level_speed_m_s",
    "converged", "iterations", "alpha_deg", "note"}."""
    import jax
    import jax.numpy as jnp

    from ._strip import dof_forces, strip_loads, strip_model
    from ._tables import naca4415_standin_tables

    planform = WingPlanform() if planform is None else planform
    if tables is None:
        tables = naca4415_standin_tables(span_m=2 * planform.semi_span_m, area_m2=2 * planform.half_area_m2,
                                         mean_chord_m=planform.mean_chord_m, edge=("clamp", "clamp"))
    strip = strip_model(model, planform)
    k = np.asarray(model.omega, float) ** 2
    lin = model.linear()

    def modal(q, qbar):
        y = lin.displacement(q)
        sl = strip_loads(strip, tables, jnp.radians(alpha_deg), qbar, 100.0, y, jnp.zeros_like(y))
        return lin.modal_load(dof_forces(strip, sl.lift, sl.torsion)) / qbar

    qd, prev, done, it = 4788.0, None, False, 0  # start at 100 psf
    for it in range(1, iterations + 1):
        a = np.asarray(jax.jacfwd(modal)(jnp.zeros(model.n_modes), qd))
        lam = np.linalg.eigvals(a / k[:, None])
        lam = lam[(np.abs(lam.imag) <= 1e-9 * np.abs(lam).max()) & (lam.real > 0)].real
        if lam.size == 0:
            return {"dynamic_pressure_pa": None, "sea_level_speed_m_s": None, "converged": True, "iterations": it,
                    "alpha_deg": alpha_deg, "note": "no divergence: the strips' aerodynamic stiffness has no "
                                                    "positive real eigenvalue"}
        prev, qd = qd, float(1.0 / lam.max())
        if abs(qd - prev) <= rtol * qd:
            done = True
            break
    return {"dynamic_pressure_pa": qd, "sea_level_speed_m_s": float(np.sqrt(2 * qd / 1.225)), "converged": done,
            "iterations": it, "alpha_deg": float(alpha_deg),
            "note": "quasi-steady strips with the flight's tables (lifting-line lift slope, Schrenk loading; "
                    "coefficients held at the 200 psf edge beyond it), twist and bending-slope feedback"}
