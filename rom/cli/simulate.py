"""``python -m rom simulate``: free-run a model under a recording's inputs."""

from __future__ import annotations

import warnings

import numpy as np

HELP = "simulate a modal-rom/1 model from rest under the u: inputs of a recording CSV"


def add_arguments(p):
    p.add_argument("--model", required=True, help="modal-rom/1 JSON file")
    p.add_argument("--inputs", required=True, help="recording CSV with t and u:<dof> columns (N)")
    p.add_argument("--out", required=True, help="output CSV: t and y:<dof> for every model DOF (m)")
    p.add_argument("--substeps", type=int, default=1, help="integration steps per sample interval (default 1)")
    p.add_argument("--method", default="cacciola-muscolino", help="cacciola-muscolino (papers') or etdrk4")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")


def run(args) -> int:
    import rom

    model = rom.load_model(args.model)
    rec = rom.read_recording(args.inputs)
    rom._files.check_writable(args.out, args.overwrite)
    forces = rec.force_matrix(model.dofs)
    resp = rom.simulate(model, forces, rec.dt, substeps=args.substeps, method=args.method, throw=False)
    sol = resp.solution
    first = int(sol.first_failure)
    if first >= 0:
        warnings.warn(
            f"solver reported {sol.result} first at t = {float(rec.t[first]):.6g} s "
            f"(sample {first}); max Newton iterations {int(np.max(sol.newton_iterations))}, "
            f"max residual {float(np.max(sol.residual)):.3g}",
            RuntimeWarning,
            stacklevel=1,
        )
    y = np.asarray(resp.y)
    out = rom.Recording(
        rec.t,
        outputs={d: y[:, i] for i, d in enumerate(model.dofs)},
        comments=[f"simulated by python -m rom simulate, method={args.method}, substeps={args.substeps}"],
    )
    rom.write_recording(args.out, out, overwrite=args.overwrite)
    print(f"wrote {args.out}: {len(rec.t)} samples, {model.n_dofs} DOFs")
    return 0 if first < 0 else 1
