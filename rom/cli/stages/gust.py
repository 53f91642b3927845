"""Stage: batched discrete 1-cosine gust encounters in level flight (CS-25.341 form; stand-in aircraft)."""

from __future__ import annotations

import numpy as np

TITLE = "Gusts: 1-cosine encounters batched over gradient length, amplitude and speed (stand-in aircraft)"


def run(ctx) -> dict:
    from rom.cli import gust

    from ._wing import run_with_wing

    if ctx.quick:
        lengths, amps, speeds, dt = np.linspace(9.0, 107.0, 4), (0.5, 1.0), (90.0, 130.0), 0.01
    else:
        lengths, amps, speeds, dt = gust.DEFAULT_LENGTHS, gust.DEFAULT_AMPLITUDES, gust.DEFAULT_SPEEDS, 0.005

    def study(wing):
        try:
            return gust.sweep(wing, lengths, amps, speeds, dt=dt, log=ctx.log)
        except RuntimeError as exc:  # every case failed: reported as a failed sweep, not raised
            if wing is None:
                raise
            return None, {"error": str(exc)}

    import rom

    v_max = rom.seed_data("composite_wing")["aircraft"]["max_speed_km_h"] / 3.6

    def failed_within(r):
        """Failed cases at or below the aircraft's published maximum speed (issue 21 point 3: what lies beyond the
        envelope is flagged, not hidden): the torsion-carrying wing twists nose-down by ~12 deg at 130 m/s, and a
        sharp gust there takes the tip strips past the tables' -12 deg edge, where the coupling can fail."""
        return [i for i in r[1]["failed_cases"] if float(r[0]["speed_m_s"][i]) <= v_max + 1e-9]

    run_ = run_with_wing(ctx, "gust sweep", study, ok=lambda r: "error" not in r[1] and not failed_within(r),
                         why=lambda r: r[1].get("error") or f"{len(failed_within(r))} of {r[1]['cases']} "
                                                             "cases within the published envelope did not converge")
    if run_.fell_back and run_.failed[0] is not None:
        gust.write_outputs(ctx.out / "gust_identified", *run_.failed, overwrite=True)
    res, summary = run_.result
    beyond = [] if res is None else [i for i in summary["failed_cases"] if float(res["speed_m_s"][i]) > v_max + 1e-9]
    summary = dict(summary, wing_source=run_.source, wing=run_.wing)  # "source" stays: the aircraft is a stand-in
    fallback, source = run_.note, run_.wing
    gust.write_outputs(ctx.out / "gust", res, summary, overwrite=True)
    c = summary["critical_case"]
    ctx.report.append(
        f"\n## {TITLE}\n\n{fallback}"
        f"Wing: {source}; gust U = U_ds/2 (1 - cos(pi s/H)), U_ds = U_ref F_g (H/107)^(1/6) (CS-25.341(a)), "
        f"level flight at {summary['altitude_m']:.0f} m, stick fixed, step {summary['dt_s']} s"
        f"{' (quick mode: 16 cases, coarser step)' if ctx.quick else ''}.\n\n"
        "| quantity | value | target |\n|---|---|---|\n"
        f"| cases in one vmap | {summary['cases']} | >= 256 (full run) |\n"
        f"| failed cases | {len(summary['failed_cases'])} ({len(beyond)} beyond the published maximum speed "
        f"{v_max:.1f} m/s) | 0 within the envelope |\n"
        f"| max root bending moment (N m) | {summary['max_root_moment_nm']:.0f} | - |\n"
        f"| max tip deflection (mm) | {summary['max_tip_deflection_mm']:.1f} | - |\n"
        f"| load factor range | {summary['min_load_factor']:.2f} .. {summary['max_load_factor']:.2f} | - |\n"
        f"| max coupling iterations | {summary['max_coupling_iterations']} | converged |\n\n"
        f"Critical case: H = {c['gradient_length_m']:.1f} m, {c['amplitude']:g} x U_ds "
        f"({c['gust_velocity_m_s']:.1f} m/s TAS) at {c['speed_m_s']:.0f} m/s. Figure: gust/gust_envelope.png.\n"
    )
    validity = _gust_validity(ctx, run_, res)
    twist = None
    if res is not None and "max_tip_twist_rad" in res:
        ok = np.asarray(res["converged"], bool)
        if ok.any():
            twist = [float(np.degrees(np.min(np.asarray(res["min_tip_twist_rad"])[ok]))),
                     float(np.degrees(np.max(np.asarray(res["max_tip_twist_rad"])[ok])))]
            ctx.report.append(f"Gust tip-strip twist (converged cases): {twist[0]:.2f} .. {twist[1]:.2f} deg "
                              "(nose-up positive; zero for a wing ROM without twist rows).\n")
    return {"composite_wing": {"torsion": {"gust_tip_twist_range_deg": twist}, "gust": {
        "cases": summary["cases"],
        "max_root_moment_nm": summary["max_root_moment_nm"],
        "max_tip_deflection_mm": summary["max_tip_deflection_mm"],
        "max_load_factor": summary["max_load_factor"],
        "failed_cases": len(summary["failed_cases"]),
        "failed_cases_beyond_published_max_speed": len(beyond),
        "published_max_speed_m_s": v_max,
        "wing": source,
        "source": run_.source,
        "fallback": run_.fell_back,
        # issue 21 point 2: the sweep against the wing ROM's identified range
        "validity": validity,
    }}}


def _gust_validity(ctx, run_, res) -> dict:
    import rom

    from .flight import _wing_used, validity_sentence

    try:
        v = rom.gust_validity(_wing_used(ctx, run_), res)
    except Exception as exc:  # noqa: BLE001 - reported in the summary and the report
        v = {"verdict": "unknown", "messages": [f"failed: {type(exc).__name__}: {exc}"]}
    ctx.report.append(validity_sentence("gust sweep", v) + "\n")
    return v
