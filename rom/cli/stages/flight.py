"""Stage: the seed-001 UAV mission with the nonlinear / linear wing ROM and a rigid wing (stand-in aircraft)."""

from __future__ import annotations


def _f(x, spec):
    return "n/a" if x is None else format(x, spec)


TITLE = "Flight: 9-step UAV mission with fluid-structure coupling (seed 001 section 4; stand-in aircraft and tables)"


def run(ctx) -> dict:
    from rom.cli import flight

    from ._wing import run_with_wing

    def why(r):
        v = r[1]["variants"]["nonlinear wing ROM"]
        return f"coupling failure {v['first_coupling_failure']}, landed={v['landed']}, crashed={v['crashed']}"

    run_ = run_with_wing(ctx, "mission", lambda wing: flight.study(wing, quick=ctx.quick, log=ctx.log),
                         ok=lambda r: flight.flown(r[1]["variants"]["nonlinear wing ROM"]), why=why)
    if run_.fell_back:
        flight.write_outputs(ctx.out / "flight_identified", run_.failed[0], run_.failed[1], overwrite=True)
        ctx.artifacts["flight_summary_identified_wing"] = run_.failed[1]
    results, summary, mission = run_.result
    summary = dict(summary, wing_source=run_.source, wing=run_.wing)  # "source" stays: the aircraft is a stand-in
    fallback, source = run_.note, run_.wing
    flight.write_outputs(ctx.out / "flight", results, summary, overwrite=True)
    ctx.artifacts["flight_summary"] = summary
    nl = summary["variants"]["nonlinear wing ROM"]
    li = summary["variants"]["linear wing ROM"]
    rg = summary["variants"]["rigid wing"]
    cmp_ = summary["nonlinear_vs_linear"]
    validity = (ctx.artifacts["wing_rom"].meta.get("validity") or {}) if run_.source == "identified" else {}
    tested = validity.get("y_max", {}).get("tip:z")
    tested_load = sum(validity.get("load_max", {}).values()) or None
    range_note = ""
    if tested is not None and nl["max_tip_deflection_mm"] is not None:
        ratio = nl["max_tip_deflection_mm"] / (1e3 * tested)
        range_note = (f" The identified ROM's static test reached {1e3 * tested:.1f} mm at the tip"
                      + (f" under {tested_load:.0f} N" if tested_load else "")
                      + f"; the flight peaks at {nl['max_tip_deflection_mm']:.1f} mm ({ratio:.2f}x)"
                      + (f" and {nl['max_lift_n']:.0f} N half-wing lift ({nl['max_lift_n'] / tested_load:.2f}x)"
                         if tested_load and nl["max_lift_n"] is not None else "")
                      + (": beyond the tested range the identified polynomial is an extrapolation (see the "
                         "static-identification section for how far its tip curve keeps rising)."
                         if ratio > 1 or (tested_load and (nl["max_lift_n"] or 0) > tested_load) else "."))
    ctx.report.append(
        f"\n## {TITLE}\n\n{fallback}"
        f"Wing: {source}. Aircraft, aero tables (NACA 4415 section model + stall + lifting line) and autopilot are "
        f"**stand-ins**. Step {summary['dt_s']} s, hold legs {mission.hold_s:g} s (errors measured after {mission.settle_s:g} s)"
        f"{' (quick mode: shortened legs, coarser step)' if ctx.quick else ''}.\n\n"
        "| quantity | nonlinear ROM | linear ROM | rigid wing | target |\n|---|---|---|---|---|\n"
        f"| altitude hold error (m) | {_f(nl['altitude_hold_error_m'], '.2f')} | {_f(li['altitude_hold_error_m'], '.2f')} | {_f(rg['altitude_hold_error_m'], '.2f')} | <= 20 |\n"  # noqa: E501
        f"| speed hold error (m/s) | {_f(nl['speed_hold_error_m_s'], '.2f')} | {_f(li['speed_hold_error_m_s'], '.2f')} | {_f(rg['speed_hold_error_m_s'], '.2f')} | <= 3 |\n"  # noqa: E501
        f"| landed | {nl['landed']} | {li['landed']} | {rg['landed']} | yes |\n"
        f"| max wing lift (N) | {_f(nl['max_lift_n'], '.0f')} | {_f(li['max_lift_n'], '.0f')} | {_f(rg['max_lift_n'], '.0f')} | ~1400 (seed Fig. 19) |\n"  # noqa: E501
        f"| max tip deflection (mm) | {_f(nl['max_tip_deflection_mm'], '.1f')} | {_f(li['max_tip_deflection_mm'], '.1f')} | 0 | (seed Fig. 22) |\n"  # noqa: E501
        f"| max coupling iterations | {nl['max_coupling_iterations']} | {li['max_coupling_iterations']} | - | converged every step: "
        f"{nl['coupling_converged_every_step'] and li['coupling_converged_every_step']} |\n\n"
        f"Nonlinear vs linear wing ROM: tip deflections differ by at most "
        f"{_f(cmp_['lift_below_800n']['max_tip_difference_mm'], '.1f')} mm while the wing lift is below 800 N and by up to "
        f"{_f(cmp_['lift_above_800n']['max_tip_difference_mm'], '.1f')} mm above it (seed: nonlinear deformation from ~800 N); "
        f"at the peak lift {_f(cmp_['at_peak_lift']['lift_n'], '.0f')} N the tip is at {_f(cmp_['at_peak_lift']['tip_nonlinear_mm'], '.1f')} mm "  # noqa: E501
        f"(nonlinear) vs {_f(cmp_['at_peak_lift']['tip_linear_mm'], '.1f')} mm (linear).{range_note}\n"
    )
    env = nl["envelope"]
    beyond = ", ".join(leg["phase"] for leg in env["legs_beyond_published_max_speed"]) or "none"
    policy = {"clamp": "held at their edge values (clamped)", "extrapolate": "extrapolated linearly",
              "error": "refused (error)"}[env["table_q_policy"]]
    start = nl["catapult_static_aeroelastic"]
    ctx.report.append(
        f"Envelope (issue 21): the papers' 9-step profile is flown as printed. Hold legs above the aircraft's published "
        f"maximum speed ({env['published_max_speed_m_s']:.1f} m/s = 370 km/h): {beyond} "
        f"({env['time_above_published_max_speed_s']:.0f} s above it, peak {_f(env['max_airspeed_m_s'], '.1f')} m/s). "
        f"Peak dynamic pressure {_f(env['max_dynamic_pressure_psf'], '.0f')} psf against the tables' "
        f"{env['table_q_range_psf'][0]:g}..{env['table_q_range_psf'][1]:g} psf: {env['time_beyond_table_q_s']:.1f} s "
        f"beyond it, where the stand-in coefficients are {policy} (rom.flight_system(table_q_policy=...)). "
        f"Static aeroelastic start on the catapult converged: {start['converged']} (residual {start['residual']:.2e}).\n"
    )
    wing_used = _wing_used(ctx, run_)
    validity = _mission_validity(ctx, wing_used, results.get("nonlinear wing ROM"))
    comparison = _rigid_vs_flexible(ctx, wing_used, results, mission)
    stability = _stability(ctx)
    torsion = _torsion(ctx, wing_used, nl)
    return {"composite_wing": dict(stability, torsion=torsion, rigid_vs_flexible=comparison, mission={
        "altitude_hold_error_m": nl["altitude_hold_error_m"],
        "speed_hold_error_m_s": nl["speed_hold_error_m_s"],
        "max_lift_n": nl["max_lift_n"],
        "max_tip_deflection_mm": nl["max_tip_deflection_mm"],
        "landed": nl["landed"],
        "max_coupling_iterations": nl["max_coupling_iterations"],
        "coupling_converged_every_step": nl["coupling_converged_every_step"],
        "wing": source,
        "source": run_.source,
        "fallback": run_.fell_back,
        # issue 21 point 3: the papers' 9-step profile flown as printed; what lies outside the envelope is flagged
        "envelope": {k: nl["envelope"][k] for k in ("published_max_speed_m_s", "legs_beyond_published_max_speed",
                                                    "max_airspeed_m_s", "max_dynamic_pressure_psf", "table_q_range_psf",
                                                    "table_q_policy", "time_beyond_table_q_s")},
        "catapult_static_converged": nl["catapult_static_aeroelastic"]["converged"],
        # issue 21 point 2: the nonlinear-wing mission against the wing ROM's identified range
        "validity": validity,
    })}


def _wing_used(ctx, run_):
    """The wing ROM the reported mission flew (the identified one, or the stand-in after a fallback)."""
    import rom

    from ._wing import IDENTIFIED, identified_wing

    wing = identified_wing(ctx)[0] if run_.source == IDENTIFIED else None
    return rom.aero.standin_wing_rom() if wing is None else wing


def _ratio(x, spec=".2f"):
    return "n/a" if x is None else ("inf" if x == "inf" else format(x, spec))


def validity_sentence(what: str, v: dict) -> str:
    """One report sentence on a validity verdict (rom.mission_validity / rom.gust_validity)."""
    if v.get("verdict") in (None, "unknown"):
        return f"Validity of the {what}: not judged ({'; '.join(v.get('messages') or ['no verdict'])})."
    eq = v.get("equilibrium") or {}
    text = (f"Validity of the {what} (rom.validity_verdict against the wing ROM's identified range, "
            f"{v.get('source') or 'static test'}): **{v['verdict']}**. Largest modal amplitude "
            f"{_ratio(v['max_modal_amplitude_ratio'])}x the identified one, tip deflection "
            f"{v['max_tip_deflection_mm']:.1f} mm = {_ratio(v['tip_deflection_ratio'])}x the tested "
            f"{_ratio(v['tested_tip_deflection_mm'], '.1f')} mm, area load at the peak {_ratio(v['peak_area_load_n'], '.0f')} N"
            f" = {_ratio(v['area_load_ratio'])}x the tested {_ratio(v['tested_area_load_n'], '.0f')} N, load factor up to "
            f"{v['max_load_factor']:.2f}; static equilibria along the path to the peak load: "
            f"{'all found' if eq.get('exists') else 'NOT all found'}"
            + (f", inside the admissible (positive-definite tangent) range: {v['inside_admissible_range']}"
               if v.get("inside_admissible_range") is not None else "") + ".")
    if v["verdict"] != "inside":
        text += (f" The {what} **extrapolates** the identified ROM beyond its static test"
                 + (" and leaves its admissible range" if v["verdict"] == "invalid" else "") + ".")
    return text


def _mission_validity(ctx, wing, res) -> dict:
    import rom

    if res is None:
        return {"verdict": "unknown", "messages": ["the nonlinear wing ROM was not flown"]}
    try:
        v = rom.mission_validity(wing, res)
    except Exception as exc:  # noqa: BLE001 - reported in the summary and the report
        v = {"verdict": "unknown", "messages": [f"failed: {type(exc).__name__}: {exc}"]}
    ctx.report.append(validity_sentence("mission", v) + "\n")
    return v


def _rigid_vs_flexible(ctx, wing, results, mission) -> dict:
    """composite_wing.rigid_vs_flexible (rom.rigid_vs_flexible), its report table and figure."""
    import matplotlib.pyplot as plt

    import rom
    from rom._files import save_figure
    from rom.cli.flight import VARIANTS

    by_key = {k: results[label] for k, label in VARIANTS.items() if label in results}
    try:
        c = rom.rigid_vs_flexible(wing, speeds=(50.0, 70.0, 100.0), altitude_m=1000.0, missions=by_key,
                                  mission=mission)
    except Exception as exc:  # noqa: BLE001 - reported, the mission's keys are still written
        msg = f"failed: {type(exc).__name__}: {exc}"
        ctx.report.append(f"\n### Rigid vs flexible wing\n\n**{msg}**\n")
        return {"status": msg}
    fig = rom.plot_rigid_vs_flexible(c)
    save_figure(fig, ctx.out / "flight" / "rigid_vs_flexible.png", overwrite=True)
    plt.close(fig)
    names = {"rigid": "rigid", "linear": "linear-flexible", "nonlinear": "nonlinear-flexible"}
    rows = []
    for i, v in enumerate(c["speeds_m_s"]):
        for k, name in names.items():
            t, fa = c["trim"][k], c["fixed_alpha"][k]
            rows.append(f"| {v:.0f} | {name} | {t['alpha_deg'][i]:.2f} | {t['wing_lift_n'][i]:.0f} | "
                        f"{fa['wing_lift_n'][i]:.0f} ({100 * (fa['lift_ratio_to_rigid'][i] - 1):+.1f} %) | "
                        f"{t['tip_deflection_mm'][i]:.1f} | {t['root_moment_nm'][i]:.0f} |")
    mrows = []
    for k, name in names.items():
        m = (c["mission"] or {}).get(k)
        if m:
            mrows.append(f"| {name} | {_ratio(m['altitude_hold_error_m'])} | {_ratio(m['speed_hold_error_m_s'])} | "
                         f"{m['max_lift_n']:.0f} | {m['max_tip_deflection_mm']:.1f} | {m['max_root_moment_nm']:.0f} | "
                         f"{m['landed']} |")
    ctx.report.append(
        "\n### Rigid vs linear-flexible vs nonlinear-flexible wing (the papers' comparison; issue 21 point 4)\n\n"
        f"Level flight (1 g trim, {c['altitude_m']:.0f} m; rom.rigid_vs_flexible): trim angle of attack, half-wing "
        "lift, tip deflection and wing-root bending moment of each variant, and the half-wing lift of each wing at "
        "the rigid wing's trim state (static aeroelastic equilibrium at the same angle of attack). The linear-"
        "flexible wing is the same ROM with its polynomial terms set to zero. Figure: flight/rigid_vs_flexible.png. "
        "All converged: " + str(c["all_converged"]) + ".\n\n"
        "| V (m/s) | wing | trim alpha (deg) | trim lift (N) | lift at the rigid trim alpha (N) | tip (mm) | "
        "root moment (N m) |\n|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n\n"
        + ("Mission (altitude tracking):\n\n| wing | altitude hold error (m) | speed hold error (m/s) | max lift (N) "
           "| max tip (mm) | max root moment (N m) | landed |\n|---|---|---|---|---|---|---|\n"
           + "\n".join(mrows) + "\n" if mrows else "")
    )
    return c


def _torsion(ctx, wing, nl) -> dict:
    """composite_wing.torsion, the flight's part (issue 21 points 1, 6): the mission's tip twist and the
    aeroelastic stability of the flown wing ROM itself, from its identified twist rows: p-k flutter and divergence
    (rom.aero.wing_modes_from_rom: Theodorsen strips, section lift slope) and the static divergence of the flight's
    own quasi-steady strips (rom.aero.strip_divergence_pressure: the tables' lifting-line slope)."""
    import numpy as np

    import rom
    from rom import aero

    out = {"mission_tip_twist_range_deg": nl.get("tip_twist_range_deg")}
    if not all(d in wing.dofs for d in aero.TWIST_DOFS):
        out["flown_rom_carries_twist"] = False
        ctx.report.append("\nTorsion: the flown wing ROM has no twist rows; the strips see no elastic twist.\n")
        return out
    out["flown_rom_carries_twist"] = True
    try:
        speeds = np.arange(10.0, 300.0 + 1e-9, 10.0 if ctx.quick else 5.0)
        s, _, _ = aero.flutter_summary(aero.wing_modes_from_rom(wing), speeds)
        out["flown_rom_flutter_speed_m_s"] = s["flutter_speed_m_s"]
        out["flown_rom_divergence_speed_m_s"] = s["divergence_speed_m_s"]
        out["flown_rom_p_k_searched_speed_range_m_s"] = s["searched_speed_range_m_s"]
    except Exception as exc:  # noqa: BLE001 - reported, the mission's keys are still written
        out["flown_rom_p_k"] = f"failed: {type(exc).__name__}: {exc}"
    try:
        out["flown_rom_strip_divergence"] = aero.strip_divergence_pressure(wing)
    except Exception as exc:  # noqa: BLE001 - reported
        out["flown_rom_strip_divergence"] = {"dynamic_pressure_pa": None, "note": f"failed: {type(exc).__name__}: {exc}"}
    mission = rom.Mission()
    q_legs = [0.5 * float(rom.isa_density(h)) * v**2 for h, v in zip(mission.altitudes_m, mission.speeds_m_s)]
    qd = out["flown_rom_strip_divergence"].get("dynamic_pressure_pa")
    q_max = max(q_legs)
    out["mission_max_hold_dynamic_pressure_pa"] = q_max
    out["mission_max_hold_q_over_strip_divergence_q"] = None if qd is None else q_max / qd
    tw = nl.get("tip_twist_range_deg") or [float("nan")] * 2

    def fmt(v, unit=" m/s"):
        return "none in the searched range" if v is None else f"{v:.1f}{unit}"

    ctx.report.append(
        "\n### Torsion in flight (issue 21 points 1, 6)\n\n"
        "The flown wing ROM carries the twist measured from the virtual modal test's leading/trailing-edge sensor pairs "
        "(see the static-identification section): elastic twist changes each strip's angle of attack, and the pitching "
        "moment about the elastic axis (Cm about the quarter chord + lift x (elastic axis - quarter chord)) loads the "
        f"twist rows. Mission tip-strip twist {tw[0]:.2f} .. {tw[1]:.2f} deg (nose-up positive; the camber moment "
        "twists the wing nose-down at speed). Flown ROM, p-k (Theodorsen, section lift slope): flutter "
        f"{fmt(out.get('flown_rom_flutter_speed_m_s'))}, divergence {fmt(out.get('flown_rom_divergence_speed_m_s'))}; "
        "the flight's own quasi-steady strips (lifting-line lift slope of the tables): static divergence at "
        + ("no dynamic pressure" if qd is None else
           f"{qd:.0f} Pa ({out['flown_rom_strip_divergence']['sea_level_speed_m_s']:.0f} m/s at sea level); the "
           f"mission's highest hold leg reaches {100 * (q_max / qd):.0f} % of it")
        + ".\n")
    return out


def _stability(ctx) -> dict:
    """composite_wing.flutter_speed_m_s / divergence_speed_m_s (+ details); a failure is reported, not raised,
    so that the mission's keys are still written."""
    from ._flutter import stability

    try:
        keys, report = stability(ctx)
    except Exception as exc:  # noqa: BLE001 - reported in the summary and the report
        import traceback

        traceback.print_exc()
        msg = f"failed: {type(exc).__name__}: {exc}"
        ctx.log(f"aeroelastic stability {msg}")
        ctx.report.append(f"\n### Aeroelastic stability\n\n**{msg}**\n")
        return {"flutter_speed_m_s": None, "divergence_speed_m_s": None, "aeroelastic_stability": {"status": msg}}
    ctx.report.append(report)
    return keys
