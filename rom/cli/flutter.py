"""``python -m rom flutter``: divergence and flutter speeds (p-k, Theodorsen strip theory) of the Goland wing or a wing ROM."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

HELP = ("divergence and flutter speeds by the p-k method with Theodorsen strip theory (the Goland wing or a wing ROM "
        "with twist): flutter.json and the V-g/V-f figure")

EXAMPLE = """\
The wing ROM (--model, modal-rom/1 JSON, the seed-001 wing: semi-span 1.5 m, chords 0.60/0.27 m) must carry
twist: {forms}. Its linear part (omega, zeta, phi) is used; modes without plunge or twist are dropped. A ROM
with only vertical DOFs (tip:z, area<i>:z) has no torsion and is refused.

Outputs in --out: flutter.json (format flutter/1: flutter_speed_m_s, flutter_frequency_rad_s,
divergence_speed_m_s -- null when none lies in the searched range --, searched_speed_range_m_s, method, V-g/V-f
data) and flutter_vg_vf.png.

A wing ROM with twist: --model WING.json --speeds 10 300 5 (the shipped rom/examples/wing_rom.json has only
vertical DOFs and is refused).

example:
  python -m rom flutter --goland --out out/flutter_goland"""


def add_arguments(p):
    from rom.aero import WING_ROM_TORSION_FORMS

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = EXAMPLE.format(forms=WING_ROM_TORSION_FORMS)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--goland", action="store_true",
                   help="the Goland (1945) wing, modes by Rayleigh-Ritz (published: 137.2 m/s, 70.7 rad/s)")
    g.add_argument("--model", default=None, help="wing ROM, modal-rom/1 JSON with twist (see below)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--speeds", nargs=3, type=float, metavar=("VMIN", "VMAX", "STEP"), default=None,
                   help="searched airspeeds in m/s (default 10 300 5; Goland 20 300 5)")
    p.add_argument("--rho", type=float, default=1.225, help="air density, kg/m^3 (default 1.225, sea level)")
    p.add_argument(
        "--bending-modes", type=int, default=3, help="Goland: cantilever bending trial functions (default 3)"
    )
    p.add_argument("--torsion-modes", type=int, default=3, help="Goland: torsion trial functions (default 3)")
    p.add_argument("--no-figure", action="store_true", help="skip the V-g/V-f figure")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs in --out")


def speed_grid(vmin: float, vmax: float, step: float) -> np.ndarray:
    if not (0 < vmin < vmax and step > 0):
        raise ValueError(f"--speeds VMIN VMAX STEP needs 0 < VMIN < VMAX and STEP > 0, got {vmin} {vmax} {step}")
    n = int(np.floor((vmax - vmin) / step + 1e-9)) + 1
    grid = vmin + step * np.arange(n)
    return grid if grid[-1] >= vmax - 1e-9 else np.append(grid, vmax)


def _nan_to_none(a):
    return [[None if not np.isfinite(x) else float(x) for x in row] for row in np.asarray(a, float)]


def payload(summary: dict, res, source: dict) -> dict:
    """flutter/1 JSON: the summary numbers, where the modes come from and the V-g / V-f data."""
    return dict({"format": "flutter/1"}, **summary, source=source, vg_vf={
        "speeds_m_s": [float(v) for v in res.speeds],
        "damping_g": _nan_to_none(res.damping),
        "frequency_rad_s": _nan_to_none(res.frequency),
        "oscillatory": np.asarray(res.oscillatory).tolist(),
        "note": "per branch (column = structural mode); g = 2 Re p / Im p, null where the root is not oscillatory"})


def run(args) -> int:
    import rom
    import rom._files
    from rom import aero

    if args.rho <= 0:
        raise ValueError(f"--rho must be positive (kg/m^3), got {args.rho}")
    out = Path(args.out)
    json_path, fig_path = out / "flutter.json", out / "flutter_vg_vf.png"
    for path in (json_path,) + (() if args.no_figure else (fig_path,)):
        rom._files.check_writable(path, args.overwrite)
    if args.goland:
        if args.bending_modes < 1 or args.torsion_modes < 1:
            raise ValueError("--bending-modes and --torsion-modes must be at least 1")
        modes = aero.goland_wing(args.bending_modes, args.torsion_modes)
        source = {"wing": "Goland wing (Goland 1945)", "parameters": aero.GOLAND, "published": aero.GOLAND_PUBLISHED,
                  "modes": modes.meta["method"]}
        default = (20.0, 300.0, 5.0)
    else:
        model = rom.load_model(args.model)
        try:
            modes = aero.wing_modes_from_rom(model)
        except ValueError as exc:
            raise ValueError(f"--model {args.model}: {exc}") from None
        source = {"wing": str(args.model), "stand_in": model.meta.get("stand_in", model.meta.get("source")),
                  "modes": modes.meta}
        default = (10.0, 300.0, 5.0)
    speeds = speed_grid(*(args.speeds or default))
    summary, res, _ = aero.flutter_summary(modes, speeds, args.rho)
    if args.goland:
        ref = aero.GOLAND_PUBLISHED
        summary["published"] = ref
        if summary["flutter_speed_m_s"] is not None:
            summary["error_vs_published_pct"] = {
                "speed": 100 * (summary["flutter_speed_m_s"] / ref["flutter_speed_m_s"] - 1),
                "frequency": 100 * (summary["flutter_frequency_rad_s"] / ref["flutter_frequency_rad_s"] - 1)}
    out.mkdir(parents=True, exist_ok=True)
    rom._files.atomic_write_text(json_path, json.dumps(payload(summary, res, source), indent=1) + "\n",
                          overwrite=args.overwrite)
    if not args.no_figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        name = "Goland wing" if args.goland else Path(args.model).name
        labels = [f"mode {i + 1} ({w:.0f} rad/s)" for i, w in enumerate(modes.omega)]
        fig = aero.flutter_figure(res, f"{name}: p-k, Theodorsen strip theory, rho = {args.rho:g} kg/m^3",
                                  summary["divergence_speed_m_s"], labels)
        rom._files.save_figure(fig, fig_path, overwrite=args.overwrite)
        plt.close(fig)
    vf, wf, vd = summary["flutter_speed_m_s"], summary["flutter_frequency_rad_s"], summary["divergence_speed_m_s"]
    lo, hi = summary["searched_speed_range_m_s"]
    print(f"flutter: {f'{vf:.2f} m/s at {wf:.2f} rad/s' if vf is not None else f'none in {lo:g}..{hi:g} m/s'}; "
          f"divergence: {f'{vd:.2f} m/s' if vd is not None else f'none in {lo:g}..{hi:g} m/s'}")
    for msg in summary["p_k_failures"]:
        print(f"warning: {msg}")
    print(f"wrote {json_path}")
    return 0
