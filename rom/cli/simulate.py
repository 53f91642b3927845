"""``python -m rom simulate``: free-run a model under a recording's inputs."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HELP = "simulate a modal-rom/1 model from rest under the u: inputs of a recording CSV"
EPILOG = ("A failing Newton solve is a result, not an input error: the samples computed up to it are written with "
          "per-step flags (columns converged, newton_iterations, residual), the first failing time is named and the "
          "exit code is 1. OUT.manifest.json lists what the run wrote.\n\n"
          "example (the shipped gear ROM from rest under the tire force of the shipped virtual drop; the drop's "
          "base\nexcitation through the mass is not part of it):\n"
          "  python -m rom simulate --model rom/examples/landing_gear_rom.json "
          "--inputs rom/examples/landing_gear_drop_A_recording.csv --out out/simulate_example.csv")


def add_arguments(p):
    p.add_argument("--model", required=True, help="modal-rom/1 JSON file")
    p.add_argument("--inputs", required=True,
                   help="recording CSV with t and u:<dof> columns (N) at DOFs of the model; its other columns are "
                        "not used")
    p.add_argument("--out", required=True, help="output CSV: t and y:<dof> for every model DOF (m)")
    p.add_argument("--substeps", type=int, default=1, help="integration steps per sample interval (default 1)")
    p.add_argument("--method", default="cacciola-muscolino", help="cacciola-muscolino (papers') or etdrk4")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")


def run(args) -> int:
    import rom
    from rom._files import OutputSet
    from rom._simulate import get_solver

    out = Path(args.out)
    outs = OutputSet(files=[out], overwrite=args.overwrite, manifest=Path(f"{out}.manifest.json"), command="simulate")
    if args.substeps < 1:
        raise ValueError(f"--substeps must be an integer >= 1, got {args.substeps}")
    get_solver(args.method)  # an unknown method is a usage error before anything runs
    model = rom.load_model(args.model)
    rec = rom.read_recording(args.inputs)
    if not rec.inputs:
        raise ValueError(f"{args.inputs}: no u:<dof> input column; from rest without forces the response is zero. "
                         f"Expected u:<dof> (N) for DOFs of the model {list(model.dofs)}")
    # only the u: inputs drive the simulation; measured y:/v:/a: channels (any DOF names) are not used
    measured = [f"{k}:{d}" for k, chans in rec._groups() if k != "u" for d in chans]
    forces = rom.Recording(rec.t, inputs=rec.inputs).force_matrix(model.dofs)
    if measured:
        print(f"{args.inputs}: using its u: input(s) {sorted(rec.inputs)}; not used: {len(measured)} measured "
              f"channel(s) ({', '.join(measured[:4])}{' ...' if len(measured) > 4 else ''})")
    with outs:
        resp = rom.simulate(model, forces, rec.dt, substeps=args.substeps, method=args.method, throw=False)
        sol = resp.solution
        first = int(sol.first_failure)
        y = np.asarray(resp.y)
        comments = [f"simulated by python -m rom simulate, method={args.method}, substeps={args.substeps}"]
        diagnostics = {}
        keep = rec.t.size
        if first >= 0:
            finite = np.all(np.isfinite(y), axis=1)
            # up to and including the first failing sample (flagged); later samples follow from a failed step
            keep = min(first + 1, rec.t.size if finite.all() else int(np.argmin(finite)))
            msg = (f"solver reported {sol.result} first at t = {float(rec.t[first]):.6g} s (sample {first}); "
                   f"max Newton iterations {int(np.max(sol.newton_iterations))}, max residual "
                   f"{float(np.nanmax(sol.residual)):.3g}; wrote the {keep} samples up to t = "
                   f"{float(rec.t[keep - 1]):.6g} s with per-step flags")
            comments.append(f"SIMULATION FAILED: {msg}")
            diagnostics = {"converged": np.asarray(sol.converged, float)[:keep],
                           "newton_iterations": np.asarray(sol.newton_iterations, float)[:keep],
                           "residual": np.asarray(sol.residual, float)[:keep]}
            if keep < 2:
                raise RuntimeError(f"the simulation failed at its first step: {msg}")
        result = rom.Recording(rec.t[:keep], outputs={d: y[:keep, i] for i, d in enumerate(model.dofs)},
                               comments=comments, diagnostics=diagnostics)
        rom.write_recording(out, result, overwrite=args.overwrite)
    if first >= 0:
        print(f"error: {msg}; see {out}", file=sys.stderr)
        return 1
    print(f"wrote {out}: {len(rec.t)} samples, {model.n_dofs} DOFs")
    return 0
