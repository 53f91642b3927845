"""``python -m rom drop``: drop the gear ROM on the seed's rig (Table 4 cases or a case file)."""

from __future__ import annotations

import json
from pathlib import Path

HELP = "drop-impact simulation of a landing-gear ROM (paper cases A/B/C or a cases CSV): JSON results and figures"
EPILOG = """\
Without --model the shipped gear ROM (rom/examples/landing_gear_rom.json) is dropped and the run says so.

example:
  python -m rom drop --case A --out out/drop_A"""


def add_arguments(p):
    p.add_argument("--model", default=None,
                   help="modal-rom/1 JSON gear model with DOF wheel:z (default: the shipped gear ROM, "
                        "rom/examples/landing_gear_rom.json, the one the reproduce job's drop stage flies)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--case", default="all", choices=["A", "B", "C", "all"], help="paper case (Table 4), default all")
    g.add_argument("--cases", default=None,
                   help="CSV with columns name, mass_kg, height_m, attitude_deg[, forward_speed_m_s, lift_factor]")
    p.add_argument("--out", required=True, help="output folder (drop_results.json and figures)")
    p.add_argument("--duration", type=float, default=0.5, help="simulated time from touchdown, s (default 0.5)")
    p.add_argument("--dt", type=float, default=5e-5, help="time step, s (default 5e-5)")
    p.add_argument("--solver", default="cacciola-muscolino", choices=list(DROP_SCHEMES),
                   help="time stepper: the papers' implicit transition-matrix step (order 2, default) or the "
                        "explicit ETDRK4 (order 4; needs dt inside RK4's region for the tire, about 1e-4 s)")
    p.add_argument("--effective-mass-rule", action="store_true",
                   help="CS-23.725(b) effective mass with the case's lift factor (off by default, like the paper)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs in --out")


DROP_SCHEMES = {
    "cacciola-muscolino": "transition-matrix (Cacciola-Muscolino) for the ROM + trapezoidal rigid mass, coupled "
                          "implicitly by Newton; order 2",
    "etdrk4": "exponential RK4 (Cox-Matthews) for the ROM + classical RK4 for the rigid mass, the rig's equations "
              "solved for the accelerations at each stage; explicit, order 4"}


def run(args) -> int:
    import warnings

    import rom
    import rom._files
    from rom._drop import drop_summary, index_result

    model_path = args.model
    if model_path is None:
        model_path = rom.examples.path("gear")
        print(f"model: the shipped gear ROM {model_path} (rom.examples 'gear': the Table 2 ROM the reproduce job's "
              "drop stage flies; linear part from a synthetic stand-in modal test); --model FILE flies another")
    # a model written with extra force laws (e.g. a diagnosed bump stop) keeps them in the drop
    augmented = rom.load_augmented(model_path)
    model = augmented.model
    if args.cases:
        cases = rom.read_cases(args.cases)
    elif args.case == "all":
        cases = [rom.PAPER_DROP_CASES[k] for k in "ABC"]
    else:
        cases = [rom.PAPER_DROP_CASES[args.case]]
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise ValueError(f"case names must be unique, got {names}")
    from rom._files import OutputSet
    from rom.cli import say_replaced

    out = Path(args.out)
    # every output checked before anything runs; all written together at the end (or none)
    outs = OutputSet([out], overwrite=args.overwrite, manifest=out / "run_manifest.json", command="drop")
    outs.plan(out / "drop_results.json")
    if not args.no_figures:
        outs.plan(*[out / f"drop_{n}_{kind}.png" for n in names for kind in ("mass", "tire", "energy")])
    say_replaced(outs)
    if not (args.duration > 0 and args.dt > 0 and args.dt < args.duration):
        raise ValueError(f"need 0 < --dt < --duration (s), got dt={args.dt}, duration={args.duration}")
    settings = rom.DropSettings(duration=args.duration, dt=args.dt,
                                save_every=max(1, int(round(5e-4 / args.dt))),
                                effective_mass_rule=args.effective_mass_rule, solver=args.solver)
    with outs, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = rom.drop_test(augmented if augmented.extra_forces else model, cases, settings=settings)
        notes = sorted({str(w.message) for w in caught})
        for n in notes:
            print(f"warning: {' '.join(n.split())}")
        results = {c.name: index_result(res, i) for i, c in enumerate(cases)}
        payload = {
            "format": "drop-results/1",
            "model": str(model_path),
            "model_source": "shipped example 'gear' (rom.examples; --model not given)" if args.model is None
            else "--model",
            "model_meta_stand_in": model.meta.get("stand_in"),
            "extra_forces": [f.to_dict() for f in augmented.extra_forces],
            "settings": {"duration_s": settings.duration, "dt_s": settings.dt, "solver": settings.solver,
                         "scheme": DROP_SCHEMES[settings.solver], "effective_mass_rule": settings.effective_mass_rule},
            "tire": "Table 3 of seed 000",
            "warnings": notes,
            "cases": {n: drop_summary(r, c, histories=True) for (n, r), c in zip(results.items(), cases)},
        }
        rom._files.atomic_write_text(
            out / "drop_results.json", json.dumps(payload, indent=1) + "\n", overwrite=args.overwrite
        )
        if not args.no_figures:
            from rom._drop_plots import save_drop_figures

            tag = "synthetic stand-in model" if model.meta.get("stand_in") else ""
            save_drop_figures(results, out, overwrite=args.overwrite, tag=tag)
    for n, s in payload["cases"].items():
        print(f"{n}: peak {s['peak_acceleration_g']:.3f} g, tire {s['peak_tire_force_n']:.1f} N, deflection "
              f"{s['max_deflection_mm']:.2f} mm, energy balance {s['energy_balance_error_pct']:.2e} % [{s['status']}]")
    print(f"wrote {out / 'drop_results.json'}")
    return 0 if all(s["succeeded"] for s in payload["cases"].values()) else 1
