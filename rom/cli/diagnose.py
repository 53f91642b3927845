"""``python -m rom diagnose``: locate a model-recording mismatch, name the missing physics, repair the model."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

HELP = ("diagnose where a model and recordings differ, which physics is missing (named, with parameters), "
        "and write the repaired model")
EPILOG = ("example (the reproduce job's diagnosis case: a synthetic stand-in with a concealed cubic stiffness; three\n"
          "candidate laws; a minute or two):\n"
          "  python -m rom diagnose --model rom/examples/diagnosis_model.json "
          "--recording rom/examples/diagnosis_train_recording.csv "
          "--validate rom/examples/diagnosis_validation_recording.csv "
          "--laws linear_stiffness cubic_stiffness coulomb_friction --synthetic --out out/diagnose_example")


def add_arguments(p):
    p.add_argument(
        "--model", default=None, help="modal-rom/1 JSON (omit: a linear baseline is identified from the recordings)"
    )
    p.add_argument(
        "--recording",
        action="append",
        required=True,
        help="training recording: CSV, or UFF .uff/.unv time histories (dataset 58) (repeatable)",
    )
    p.add_argument("--validate", action="append", default=[], help="held-out recording, CSV or UFF (repeatable)")
    p.add_argument("--out", required=True, help="output folder: diagnosis.json, report.md, figures, augmented.json")
    p.add_argument("--laws", nargs="*", default=None, help="candidate laws (default: the whole library)")
    p.add_argument("--max-terms", type=int, default=3,
                   help="most laws added, one per round, all refitted jointly (default 3)")
    p.add_argument("--sensors", default=None,
                   help="sensor CSV: mode-shape rows of measurement points that are not model DOFs (header 'name' "
                        "then one column per mode); needs --model (default: the model file's 'sensors' block)")
    p.add_argument("--synthetic", action="store_true", help="label outputs as synthetic stand-in data")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")


FILES = ("diagnosis.json", "report.md", "augmented.json", "residual.png", "residual_spectrum.png",
         "restoring_force.png", "before_after.png", "unexplained.png")


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import identification
    import rom
    import rom._files
    from rom._files import OutputSet
    from rom.cli import say_replaced

    out = Path(args.out)
    outs = OutputSet([out], overwrite=args.overwrite, manifest=out / "run_manifest.json", command="diagnose")
    outs.plan(*[out / name for name in FILES])
    say_replaced(outs)
    model = rom.load_model(args.model) if args.model else None
    sensors = None
    if args.sensors:
        if model is None:
            raise ValueError("--sensors: mode-shape rows belong to a model's modes; give --model too")
        sensors = rom._io.read_sensors(args.sensors, model)
    recs = [identification.read_recording_any(p) for p in args.recording]
    val = [identification.read_recording_any(p) for p in args.validate]
    synthetic = args.synthetic or any("synthetic" in c.lower() for r in recs + val for c in r.comments)
    kw: dict[str, Any] = {} if args.laws is None else {"laws": tuple(args.laws)}
    with outs:  # all outputs or none
        diag = identification.diagnose(recs, val or None, model, synthetic=synthetic, max_terms=args.max_terms,
                                       sensors=sensors, **kw)
        rom._files.atomic_write_text(
            out / "diagnosis.json", json.dumps(diag.to_dict(), indent=1) + "\n", args.overwrite
        )
        rom._files.atomic_write_text(out / "report.md", diag.report(), args.overwrite)
        rom.save_augmented(out / "augmented.json", diag.augmented, overwrite=args.overwrite)
        for name, fig in diag.plots().items():
            rom._files.save_figure(fig, out / f"{name}.png", overwrite=args.overwrite)
            plt.close(fig)
    print("missing physics: " + (", ".join(f"{c.name} at {c.dof}" for c in diag.missing_physics) or "none"))
    print(f"explained: {str(diag.explained).lower()} (residual {diag.residual_over_noise:.3g} x noise floor)")
    print(f"validation NRMSE {diag.baseline_fit.nrmse_validation:.4g} -> {diag.augmented_fit.nrmse_validation:.4g}")
    print(f"wrote {out}/diagnosis.json, report.md, augmented.json and figures")
    return 0
