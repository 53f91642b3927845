"""``python -m rom gust``: batched 1-cosine gust encounters of the flexible UAV in level flight."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from rom._files import atomic_write_bytes, atomic_write_text, save_figure

HELP = "sweep discrete 1-cosine gusts (CS-25.341 form) over gradient length, amplitude and speed in one vmap"
EPILOG = """\
example (the shipped wing ROM, two gusts at one speed):
  python -m rom gust --model rom/examples/wing_rom.json --lengths 30 90 --amplitudes 1 --speeds 90 --out out/gust_example"""

DEFAULT_LENGTHS = tuple(np.linspace(9.0, 107.0, 16).round(3))
DEFAULT_AMPLITUDES = (0.25, 0.5, 0.75, 1.0)
DEFAULT_SPEEDS = (70.0, 90.0, 110.0, 130.0)


def add_arguments(p):
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--model", default=None, help="wing ROM (modal-rom/1 JSON); default: stand-in")
    p.add_argument(
        "--lengths", type=float, nargs="+", default=list(DEFAULT_LENGTHS), help="gust gradients H in m (9..107)"
    )
    p.add_argument("--amplitudes", type=float, nargs="+", default=list(DEFAULT_AMPLITUDES),
                   help="factors on the design gust velocity U_ds")
    p.add_argument("--speeds", type=float, nargs="+", default=list(DEFAULT_SPEEDS), help="airspeeds in m/s")
    p.add_argument("--altitude", type=float, default=1000.0, help="flight altitude in m (default 1000)")
    p.add_argument("--dt", type=float, default=0.005, help="time step in s (default 0.005)")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")


def check_lengths(lengths):
    bad = [h for h in lengths if not 9.0 <= h <= 107.0]
    if bad:
        raise ValueError(f"gust gradient lengths must lie in 9..107 m (CS-25.341(a)(3)), got {bad}")


def sweep(wing=None, lengths=DEFAULT_LENGTHS, amplitudes=DEFAULT_AMPLITUDES, speeds=DEFAULT_SPEEDS,
          altitude=1000.0, dt=0.005, log=print):
    """Run the sweep; returns (arrays by name, summary dict)."""
    import rom

    check_lengths(lengths)
    if min(speeds) <= 0:
        raise ValueError(f"--speeds must be positive airspeeds in m/s, got {list(speeds)}")
    if not dt > 0:
        raise ValueError(f"--dt must be > 0 s, got {dt}")
    wing = rom.aero.standin_wing_rom() if wing is None else wing
    rom.aero.check_wing_model(wing)
    setup = rom.GustSetup(altitude_m=float(altitude), dt=float(dt))
    t0 = time.perf_counter()
    res = rom.gust_sweep(wing, lengths, amplitudes, speeds, setup)
    secs = time.perf_counter() - t0
    n = int(res["gradient_length_m"].size)
    ok = res["converged"] & np.isfinite(res["max_root_moment_nm"])
    failed = np.flatnonzero(~ok)
    if not ok.any():
        raise RuntimeError(f"all {ok.size} gust cases failed (coupling did not converge)")
    good = {k: np.where(ok.reshape(ok.shape + (1,) * (v.ndim - 1)), v, np.nan) if v.dtype.kind == "f" else v
            for k, v in res.items()}
    k = int(np.nanargmax(good["max_root_moment_nm"]))
    summary = {
        "source": "stand-in",
        "note": "synthetic UAV, aero tables and (unless --model) wing ROM; 1-cosine gusts of CS-25.341(a)",
        "cases": n,
        "altitude_m": float(altitude),
        "dt_s": float(dt),
        "max_root_moment_nm": float(np.nanmax(good["max_root_moment_nm"])),
        "max_tip_deflection_mm": float(1e3 * np.nanmax(good["max_tip_deflection_m"])),
        "max_load_factor": float(np.nanmax(good["max_load_factor"])),
        "min_load_factor": float(np.nanmin(good["min_load_factor"])),
        "max_coupling_iterations": int(res["max_coupling_iterations"].max()),
        "failed_cases": [int(i) for i in failed],
        "critical_case": {
            "gradient_length_m": float(res["gradient_length_m"][k]),
            "amplitude": float(res["amplitude"][k]),
            "speed_m_s": float(res["speed_m_s"][k]),
            "gust_velocity_m_s": float(res["gust_velocity_m_s"][k]),
        },
        "seconds": round(secs, 2),
    }
    log(
        f"{n} gust cases in one vmap: {secs:.1f} s; max root moment {summary['max_root_moment_nm']:.0f} N m, "
        f"max tip {summary['max_tip_deflection_mm']:.1f} mm, n_z {summary['min_load_factor']:.2f}..{summary['max_load_factor']:.2f}, "
        f"failed {len(failed)}"
    )
    return res, summary


def write_outputs(out: Path, res, summary, overwrite: bool):
    import io

    import matplotlib.pyplot as plt

    import rom

    out.mkdir(parents=True, exist_ok=True)
    fig = rom.plot_gust_envelope(res)
    save_figure(fig, out / "gust_envelope.png", overwrite=overwrite)
    plt.close(fig)
    atomic_write_text(out / "gust_summary.json", json.dumps(summary, indent=2) + "\n", overwrite=overwrite)
    buf = io.BytesIO()
    # pyright checks a ** dict against every keyword of savez (allow_pickle: bool); these name arrays
    np.savez(buf, **{k: np.asarray(v) for k, v in res.items()})  # pyright: ignore[reportArgumentType]
    atomic_write_bytes(out / "gust_cases.npz", buf.getvalue(), overwrite=overwrite)
    return [out / "gust_envelope.png", out / "gust_summary.json", out / "gust_cases.npz"]


def run(args) -> int:
    import rom
    from rom._files import OutputSet
    from rom.cli import say_replaced

    out = Path(args.out)
    outs = OutputSet([out], overwrite=args.overwrite, manifest=out / "run_manifest.json", command="gust")
    outs.plan(*[out / name for name in ("gust_envelope.png", "gust_summary.json", "gust_cases.npz")])
    say_replaced(outs)
    wing = rom.load_model(args.model) if args.model else None
    with outs:  # all outputs or none
        res, summary = sweep(wing, args.lengths, args.amplitudes, args.speeds, args.altitude, args.dt)
        files = write_outputs(out, res, summary, args.overwrite)
    print("wrote " + ", ".join(str(f) for f in files))
    return 0 if not summary["failed_cases"] else 1
