"""``python -m rom flight``: the seed-001 UAV mission with the nonlinear wing ROM, the linear ROM and a rigid wing."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from rom._files import atomic_write_text, save_figure

HELP = "fly the 9-step UAV mission (stand-in aircraft/tables) with nonlinear, linear and rigid wing; figures + JSON"
EPILOG = """\
example (the shipped wing ROM, CI-sized mission; minutes, mostly XLA compilation):
  python -m rom flight --quick --model rom/examples/wing_rom.json --out out/flight_example"""


def add_arguments(p):
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--model", default=None, help="wing ROM (modal-rom/1 JSON) with tip:z and area1..6:z; default: stand-in"
    )
    p.add_argument("--quick", action="store_true", help="short hold legs and a coarser step (CI-sized)")
    p.add_argument("--dt", type=float, default=None, help="time step in s (default 0.01, quick 0.025)")
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS),
                   help="wing variants to fly (default all three; nonlinear and linear share one compiled program)")
    p.add_argument(
        "--table-q-policy",
        default="clamp",
        choices=["clamp", "extrapolate", "error"],
        help="aero tables beyond their 0..200 psf dynamic-pressure range: hold the 200 psf values (default), "
        "extrapolate linearly, or stop with an error; clamping/extrapolation is counted in the summary's "
        "envelope",
    )
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")


VARIANTS = {"nonlinear": "nonlinear wing ROM", "linear": "linear wing ROM", "rigid": "rigid wing"}


def same_structure_linear(model):
    """The linear ROM with the same pytree structure (zero polynomial coefficients): one compiled program."""
    import jax.numpy as jnp

    import rom

    zeros = lambda a: None if a is None else jnp.zeros_like(a)  # noqa: E731
    return rom.ModalROM(model.omega, model.zeta, model.phi, model.dofs, zeros(model.quadratic), zeros(model.cubic),
                        meta=model.meta)  # same meta: same static structure, no recompilation


def settings(quick: bool, dt=None):
    import rom

    if quick:
        return rom.Mission(hold_s=25.0, settle_s=12.0), (0.025 if dt is None else dt)
    return rom.Mission(), (0.01 if dt is None else dt)


def study(wing=None, quick: bool = False, dt=None, log=print, variants=tuple(VARIANTS), table_q_policy: str = "clamp"):
    """Fly the mission with every variant (or those named); returns (results by label, summary dict, mission).

    ``table_q_policy``: :func:`rom.flight_system`'s choice beyond the tables' dynamic-pressure range."""
    import jax

    import rom

    wing = rom.aero.standin_wing_rom() if wing is None else wing
    rom.aero.check_wing_model(wing)
    mission, dt = settings(quick, dt)
    systems = {
        "nonlinear": lambda: rom.flight_system(wing, table_q_policy=table_q_policy),
        "linear": lambda: rom.flight_system(same_structure_linear(wing), table_q_policy=table_q_policy),
        "rigid": lambda: rom.flight_system(wing, rigid=True, table_q_policy=table_q_policy),
    }
    results, per = {}, {}
    for key in [k for k in VARIANTS if k in variants]:
        label, fs = VARIANTS[key], systems[key]()
        t0 = time.perf_counter()
        res = rom.fly_mission(fs, mission, dt=dt)
        res = jax.tree.map(np.asarray, res)
        secs = time.perf_counter() - t0
        bad = np.flatnonzero(~res.converged)
        first_failure = None if bad.size == 0 else {"time_s": float(res.t[bad[0]]), "phase": int(res.phase[bad[0]]),
                                                    "phase_name": rom.PHASES[int(res.phase[bad[0]])]}
        holds = rom.hold_errors(res, mission)
        alive = res.t <= (res.touchdown[0] if res.landed else res.t[-1])
        per[label] = {
            "altitude_hold_error_m": max(v["altitude_error_m"] for v in holds.values()),
            "speed_hold_error_m_s": max(v["speed_error_m_s"] for v in holds.values()),
            "legs": holds,
            "max_lift_n": float(np.max(res.wing_lift[alive])),
            "max_tip_deflection_mm": float(1e3 * np.max(np.abs(res.tip_z[alive]))),
            # elastic twist of the outermost strip (nose-up deg; zero without twist rows)
            "tip_twist_range_deg": [float(np.degrees(np.min(res.tip_twist[alive]))),
                                    float(np.degrees(np.max(res.tip_twist[alive])))],
            "max_root_moment_nm": float(np.max(res.root_moment[alive])),
            "max_load_factor": float(np.max(res.load_factor[alive])),
            "max_coupling_iterations": int(np.max(res.iterations)),
            "coupling_converged_every_step": bool(np.all(res.converged)),
            "steps_outside_aero_table": int(np.sum(res.table_saturated)),
            "landed": bool(res.landed),
            "crashed": bool(res.crashed),
            "touchdown": {"time_s": float(res.touchdown[0]), "sink_rate_m_s": float(-res.touchdown[1]),
                          "airspeed_m_s": float(res.touchdown[2]), "pitch_deg": float(np.degrees(res.touchdown[3]))},
            "first_coupling_failure": first_failure,
            # the wing's static aeroelastic equilibrium on the catapult rail (Newton, residual checked)
            "catapult_static_aeroelastic": {"converged": bool(res.catapult_static_converged),
                                            "residual": float(res.catapult_static_residual)},
            "envelope": rom.mission_envelope(res, mission, fs.tables),
            "seconds": round(secs, 2),
        }
        per[label] = _finite(per[label])
        v = per[label]
        fmt = lambda x, spec: "n/a" if x is None else format(x, spec)  # noqa: E731
        log(f"{label}: landed={v['landed']} alt err {fmt(v['altitude_hold_error_m'], '.2f')} m, "
            f"speed err {fmt(v['speed_hold_error_m_s'], '.2f')} m/s, max lift {fmt(v['max_lift_n'], '.0f')} N, "
            f"tip {fmt(v['max_tip_deflection_mm'], '.1f')} mm, coupling iters <= {v['max_coupling_iterations']}, "
            f"first failure {v['first_coupling_failure']} ({secs:.1f} s)")
        if not v["catapult_static_aeroelastic"]["converged"]:
            log(f"warning: {label}: the static aeroelastic start on the catapult did not converge "
                f"(residual {v['catapult_static_aeroelastic']['residual']:.3g})")
        env = v["envelope"]
        if env["legs_beyond_published_max_speed"] or env["steps_beyond_table_q"]:
            log(f"{label}: envelope: legs above the published maximum speed {env['published_max_speed_m_s']:.1f} m/s: "
                f"{[leg['speed_m_s'] for leg in env['legs_beyond_published_max_speed']]}; max dynamic pressure "
                f"{fmt(env['max_dynamic_pressure_psf'], '.0f')} psf, {fmt(env['time_beyond_table_q_s'], '.1f')} s "
                "beyond the tables' "
                f"{env['table_q_range_psf'][1]:g} psf (policy {env['table_q_policy']!r})")
        results[label] = res
    both = "nonlinear wing ROM" in results and "linear wing ROM" in results
    comparison = compare_nonlinear_linear(results["nonlinear wing ROM"], results["linear wing ROM"]) if both else None
    summary = {
        "source": "stand-in",
        "note": "synthetic UAV, aero tables and (unless --model) wing ROM; not the seed's flight test",
        "dt_s": dt,
        "mission": {"hold_s": mission.hold_s, "settle_s": mission.settle_s},
        "variants": per,
        "nonlinear_vs_linear": None if comparison is None else _finite(comparison),
    }
    return results, summary, mission


def _finite(d):
    """NaN/inf -> None so that the summary stays valid JSON (a failed variant is reported, not hidden)."""
    if isinstance(d, dict):
        return {k: _finite(v) for k, v in d.items()}
    if isinstance(d, float) and not np.isfinite(d):
        return None
    return d


def flown(v: dict) -> bool:
    """The variant flew the whole mission: landed, converged every step."""
    return bool(v["landed"] and v["coupling_converged_every_step"] and not v["crashed"])


def compare_nonlinear_linear(nl, li) -> dict:
    """Where the nonlinear and linear wing ROM differ: tip deflection by lift band (below / above 800 N)."""
    n = min(len(nl.t), len(li.t))
    lift = np.asarray(nl.wing_lift[:n])
    dtip = 1e3 * np.abs(np.asarray(nl.tip_z[:n]) - np.asarray(li.tip_z[:n]))
    alive = np.asarray(nl.t[:n]) <= (nl.touchdown[0] if nl.landed else nl.t[-1])
    out = {}
    for name, m in (("lift_below_800n", (lift < 800) & alive), ("lift_above_800n", (lift >= 800) & alive)):
        out[name] = {"samples": int(m.sum()),
                     "max_tip_difference_mm": float(dtip[m].max()) if m.any() else 0.0,
                     "mean_tip_difference_mm": float(dtip[m].mean()) if m.any() else 0.0}
    k = int(np.argmax(np.where(alive, lift, -np.inf)))
    out["at_peak_lift"] = {"lift_n": float(lift[k]), "tip_nonlinear_mm": float(1e3 * nl.tip_z[k]),
                           "tip_linear_mm": float(1e3 * li.tip_z[k])}
    return out


def write_outputs(out: Path, results, summary, overwrite: bool) -> list:
    import matplotlib.pyplot as plt

    import rom

    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name, fn in (("flight_state.png", rom.plot_flight_state), ("wing_loads.png", rom.plot_wing_loads)):
        fig = fn(results)
        save_figure(fig, out / name, overwrite=overwrite)
        plt.close(fig)
        files.append(out / name)
    atomic_write_text(out / "flight_summary.json", json.dumps(summary, indent=2) + "\n", overwrite=overwrite)
    files.append(out / "flight_summary.json")
    return files


def run(args) -> int:
    import rom
    from rom._files import OutputSet
    from rom.cli import say_replaced

    out = Path(args.out)
    outs = OutputSet([out], overwrite=args.overwrite, manifest=out / "run_manifest.json", command="flight")
    outs.plan(*[out / name for name in ("flight_state.png", "wing_loads.png", "flight_summary.json")])
    say_replaced(outs)
    if args.dt is not None and not args.dt > 0:
        raise ValueError(f"--dt must be > 0 s, got {args.dt}")
    wing = rom.load_model(args.model) if args.model else None
    with outs:  # all outputs or none
        results, summary, _ = study(wing, quick=args.quick, dt=args.dt, variants=args.variants,
                                    table_q_policy=args.table_q_policy)
        files = write_outputs(out, results, summary, args.overwrite)
    print("wrote " + ", ".join(str(f) for f in files))
    ok = all(v["landed"] and v["coupling_converged_every_step"] for v in summary["variants"].values())
    return 0 if ok else 1
