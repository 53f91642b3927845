"""Aeroelastic stability of the composite wing for the flight stage: flutter and divergence speeds.

The structure is the virtual wing article (``ctx.artifacts["wing_article"]``, else built here): its linear
bending + torsion FE modes (:func:`rom.articles.wing_flutter_modes`) -- a synthetic STAND-IN of the seed's wing,
which publishes no mode shapes, no elastic axis and no section mass distribution -- with the stand-in NACA 4415
section lift slope of :mod:`rom.aero`, elastic axis at 35 % chord and the centre of mass on it, at sea level.
Method: :func:`rom.aero.pk_flutter` (p-k, Theodorsen strip theory) and :func:`rom.aero.divergence_speed`; the same
code's Goland-wing result is reported beside it as the method's benchmark (published 137.2 m/s, 70.7 rad/s).
"""

from __future__ import annotations

import json

import numpy as np

N_MODES = 8  # article modes 1-8 (flap bending, torsion, in-plane: the in-plane ones are dropped) up to ~400 Hz


def stability(ctx) -> tuple[dict, str]:
    """(composite_wing keys, report markdown) of the flutter/divergence analysis; figures and JSON in out/flutter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import rom
    import rom._files
    from rom import aero
    from rom.articles import wing_article, wing_flutter_modes
    from rom.cli.flutter import payload

    article = ctx.artifacts.get("wing_article")
    if article is None:
        ctx.log("no wing_article artefact in this run: building the virtual wing article for the flutter analysis")
        article = wing_article()
    step = 10.0 if ctx.quick else 5.0
    speeds = np.arange(10.0, 300.0 + 1e-9, step)
    modes = wing_flutter_modes(article, N_MODES)
    summary, res, _ = aero.flutter_summary(modes, speeds)
    # the benchmark on a 10 m/s grid (its flutter point is refined by Brent, the grid only brackets it)
    goland, gres, _ = aero.flutter_summary(aero.goland_wing(), np.arange(20.0, 300.0 + 1e-9, 10.0))
    out = ctx.out / "flutter"
    out.mkdir(parents=True, exist_ok=True)
    source = {"wing": "virtual composite wing article (synthetic stand-in FE model)", "modes": modes.meta}
    rom._files.atomic_write_text(out / "flutter.json", json.dumps(payload(summary, res, source), indent=1) + "\n",
                          overwrite=True)
    rom._files.atomic_write_text(out / "goland_flutter.json", json.dumps(payload(goland, gres, {"wing": "Goland"}),
                                                                 indent=1) + "\n", overwrite=True)
    labels = [f"mode {k} ({f:.0f} Hz)" for k, f in zip(modes.meta["article_modes_used"], modes.meta["frequencies_hz"])]
    fig = aero.flutter_figure(res, "composite wing (stand-in article modes, NACA 4415 stand-in lift slope): p-k, "
                              "Theodorsen strip theory, sea level", summary["divergence_speed_m_s"], labels)
    rom._files.save_figure(fig, out / "composite_wing_vg_vf.png", overwrite=True)
    plt.close(fig)
    fig = aero.flutter_figure(gres, "Goland wing (benchmark): p-k, Theodorsen strip theory, sea level",
                              goland["divergence_speed_m_s"])
    rom._files.save_figure(fig, out / "goland_vg_vf.png", overwrite=True)
    plt.close(fig)

    v_max = rom.seed_data("composite_wing")["aircraft"]["max_speed_km_h"] / 3.6
    lo, hi = summary["searched_speed_range_m_s"]
    keys = {
        "flutter_speed_m_s": summary["flutter_speed_m_s"],
        "divergence_speed_m_s": summary["divergence_speed_m_s"],
        "aeroelastic_stability": {
            "status": "ok",
            "flutter_frequency_rad_s": summary["flutter_frequency_rad_s"],
            "searched_speed_range_m_s": [lo, hi],
            "divergence_speed_eigenvalue_m_s": summary["divergence_speed_eigenvalue_m_s"],
            "published_max_speed_m_s": v_max,
            "method": summary["method"],
            "structure": "linear bending + torsion modes of the virtual wing article (STAND-IN), modes "
                         f"{modes.meta['article_modes_used']}; elastic axis 35 % chord, centre of mass on it; "
                         "section lift slope 0.95 x 2 pi (stand-in NACA 4415); sea level",
            "p_k_converged_everywhere": summary["p_k_converged_everywhere"],
            "p_k_failures": summary["p_k_failures"],
            "goland_benchmark": {"flutter_speed_m_s": goland["flutter_speed_m_s"],
                                 "flutter_frequency_rad_s": goland["flutter_frequency_rad_s"],
                                 "divergence_speed_m_s": goland["divergence_speed_eigenvalue_m_s"],
                                 "published": aero.GOLAND_PUBLISHED},
        },
    }

    def fmt(v, unit=" m/s"):
        return f"none in {lo:g}..{hi:g} m/s" if v is None else f"{v:.1f}{unit}"

    vd = summary["divergence_speed_m_s"]
    margin = ""
    if summary["divergence_speed_eigenvalue_m_s"] is not None:
        # divergence is set by dynamic pressure: compare it with the mission's hold legs at their altitudes
        q_d = 0.5 * summary["air_density_kg_m3"] * summary["divergence_speed_eigenvalue_m_s"] ** 2
        mission = rom.Mission()
        legs = [{"altitude_m": h, "speed_m_s": v, "dynamic_pressure_pa": 0.5 * float(rom.isa_density(h)) * v**2}
                for h, v in zip(mission.altitudes_m, mission.speeds_m_s)]
        beyond = [leg for leg in legs if leg["dynamic_pressure_pa"] >= q_d]
        keys["aeroelastic_stability"]["divergence_dynamic_pressure_pa"] = q_d
        keys["aeroelastic_stability"]["mission_hold_legs_beyond_divergence"] = beyond
        margin = (
            f"Divergence dynamic pressure {q_d:.0f} Pa (sea-level speed {summary['divergence_speed_eigenvalue_m_s']:.1f} m/s, "
            f"{summary['divergence_speed_eigenvalue_m_s'] / v_max:.2f}x the published maximum speed {v_max:.1f} m/s). "
            + (
                "Mission hold legs at or beyond it: "
                + ", ".join(
                    f"{leg['speed_m_s']:g} m/s at {leg['altitude_m']:g} m ({leg['dynamic_pressure_pa']:.0f} Pa)"
                    for leg in beyond
                )
                + " -- this stand-in wing would diverge there by p-k strip theory with the section lift slope; the "
                "flown wing ROM carries the identified torsion, and the flight's strips (lifting-line lift slope) put "
                "its static divergence higher (composite_wing.torsion.flown_rom_strip_divergence)."
                if beyond
                else "No mission hold leg reaches it."
            )
        )
    gv, gw = goland["flutter_speed_m_s"], goland["flutter_frequency_rad_s"]
    report = (
        "\n### Aeroelastic stability (p-k, Theodorsen strip theory)\n\n"
        f"Structure: {keys['aeroelastic_stability']['structure']}. Searched {lo:g}..{hi:g} m/s in steps of {step:g} m/s.\n\n"
        "| | flutter speed | flutter frequency | divergence speed |\n|---|---|---|---|\n"
        f"| composite wing (stand-in) | {fmt(summary['flutter_speed_m_s'])} | "
        f"{fmt(summary['flutter_frequency_rad_s'], ' rad/s') if summary['flutter_frequency_rad_s'] else '-'} | {fmt(vd)} |\n"
        f"| Goland wing (same code) | {fmt(gv)} | {fmt(gw, ' rad/s')} | {fmt(goland['divergence_speed_eigenvalue_m_s'])} |\n"
        f"| Goland wing, published (strip theory) | 137.2 m/s | 70.7 rad/s | |\n\n"
        f"{margin} p-k converged at every point: {summary['p_k_converged_everywhere']}"
        f"{' (' + str(len(summary['p_k_failures'])) + ' points on heavily damped branches did not; listed in flutter/flutter.json)' if summary['p_k_failures'] else ''}. "  # noqa: E501
        "Figures: `flutter/composite_wing_vg_vf.png`, `flutter/goland_vg_vf.png`.\n"
    )
    return keys, report
