"""Stage: the seed-001 UAV mission with the nonlinear / linear wing ROM and a rigid wing (stand-in aircraft)."""

from __future__ import annotations

def _f(x, spec):
    return "n/a" if x is None else format(x, spec)


TITLE = "Flight: 9-step UAV mission with fluid-structure coupling (seed 001 section 4; stand-in aircraft and tables)"


def run(ctx) -> dict:
    from rom.cli import flight

    wing = ctx.artifacts.get("wing_rom")
    source = "identified wing ROM (static-identification stage)" if wing is not None else "stand-in wing ROM (rom.aero.standin_wing_rom)"
    if wing is not None:
        import rom

        try:
            rom.aero.check_wing_model(wing)
        except ValueError as exc:
            ctx.log(f"wing_rom artefact unusable for flight ({exc}); using the stand-in")
            wing, source = None, "stand-in wing ROM (artefact lacked the load DOFs)"
    results, summary, mission = flight.study(wing, quick=ctx.quick, log=ctx.log)
    fallback = ""
    if wing is not None and not flight.flown(summary["variants"]["nonlinear wing ROM"]):
        v = summary["variants"]["nonlinear wing ROM"]
        fallback = (f"The identified wing ROM did not fly the mission (coupling failure "
                    f"{v['first_coupling_failure']}, landed={v['landed']}): its unidentified torsion/cubic "
                    f"directions (the static test fixes only part of them) let the wing diverge at high dynamic "
                    f"pressure. The numbers below are from the stand-in wing ROM instead; the failed run is in "
                    f"flight_identified/flight_summary.json.\n\n")
        ctx.log("identified wing ROM failed in flight; flying the stand-in wing ROM for the summary")
        flight.write_outputs(ctx.out / "flight_identified", results, summary, overwrite=True)
        ctx.artifacts["flight_summary_identified_wing"] = summary
        results, summary, mission = flight.study(None, quick=ctx.quick, log=ctx.log)
        source = "stand-in wing ROM (fallback, see above)"
    flight.write_outputs(ctx.out / "flight", results, summary, overwrite=True)
    ctx.artifacts["flight_summary"] = summary
    nl = summary["variants"]["nonlinear wing ROM"]
    li = summary["variants"]["linear wing ROM"]
    rg = summary["variants"]["rigid wing"]
    cmp_ = summary["nonlinear_vs_linear"]
    ctx.report.append(
        f"\n## {TITLE}\n\n{fallback}"
        f"Wing: {source}. Aircraft, aero tables (NACA 4415 section model + stall + lifting line) and autopilot are "
        f"**stand-ins**. Step {summary['dt_s']} s, hold legs {mission.hold_s:g} s (errors measured after {mission.settle_s:g} s)"
        f"{' (quick mode: shortened legs, coarser step)' if ctx.quick else ''}.\n\n"
        "| quantity | nonlinear ROM | linear ROM | rigid wing | target |\n|---|---|---|---|---|\n"
        f"| altitude hold error (m) | {_f(nl['altitude_hold_error_m'], '.2f')} | {_f(li['altitude_hold_error_m'], '.2f')} | {_f(rg['altitude_hold_error_m'], '.2f')} | <= 20 |\n"
        f"| speed hold error (m/s) | {_f(nl['speed_hold_error_m_s'], '.2f')} | {_f(li['speed_hold_error_m_s'], '.2f')} | {_f(rg['speed_hold_error_m_s'], '.2f')} | <= 3 |\n"
        f"| landed | {nl['landed']} | {li['landed']} | {rg['landed']} | yes |\n"
        f"| max wing lift (N) | {_f(nl['max_lift_n'], '.0f')} | {_f(li['max_lift_n'], '.0f')} | {_f(rg['max_lift_n'], '.0f')} | ~1400 (seed Fig. 19) |\n"
        f"| max tip deflection (mm) | {_f(nl['max_tip_deflection_mm'], '.1f')} | {_f(li['max_tip_deflection_mm'], '.1f')} | 0 | (seed Fig. 22) |\n"
        f"| max coupling iterations | {nl['max_coupling_iterations']} | {li['max_coupling_iterations']} | - | converged every step: "
        f"{nl['coupling_converged_every_step'] and li['coupling_converged_every_step']} |\n\n"
        f"Nonlinear vs linear wing ROM: tip deflections differ by at most "
        f"{_f(cmp_['lift_below_800n']['max_tip_difference_mm'], '.1f')} mm while the wing lift is below 800 N and by up to "
        f"{_f(cmp_['lift_above_800n']['max_tip_difference_mm'], '.1f')} mm above it (seed: nonlinear deformation from ~800 N); "
        f"at the peak lift {_f(cmp_['at_peak_lift']['lift_n'], '.0f')} N the tip is at {_f(cmp_['at_peak_lift']['tip_nonlinear_mm'], '.1f')} mm "
        f"(nonlinear) vs {_f(cmp_['at_peak_lift']['tip_linear_mm'], '.1f')} mm (linear).\n"
    )
    return {"composite_wing": {"mission": {
        "altitude_hold_error_m": nl["altitude_hold_error_m"],
        "speed_hold_error_m_s": nl["speed_hold_error_m_s"],
        "max_lift_n": nl["max_lift_n"],
        "max_tip_deflection_mm": nl["max_tip_deflection_mm"],
        "landed": nl["landed"],
        "max_coupling_iterations": nl["max_coupling_iterations"],
        "wing": source,
        "source": "stand-in",
    }}}
