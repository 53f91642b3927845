"""``python -m rom static``: quadratic/cubic modal stiffness of a linear ROM from a static test CSV."""

from __future__ import annotations

import warnings
from pathlib import Path

HELP = "identify quadratic/cubic modal stiffness from a static test CSV (load:<dof> N, y:<dof> m); writes modal-rom/1"
EPILOG = ("The model's linear part (omega, zeta, phi) is used; polynomial terms it already has are replaced.\n\n"
          "example (seed 000 Table 2 on the linear part of the shipped gear ROM, mode 1 only):\n"
          "  python -m rom static --model rom/examples/landing_gear_rom.json "
          "--static rom/examples/landing_gear_table2_static_test.csv --modes 1 --out out/static_example/gear_table2.json")


def add_arguments(p):
    p.add_argument("--model", required=True, help="linear modal-rom/1 JSON (omega, phi from the modal test)")
    p.add_argument("--static", required=True, help="static test CSV: load:<dof> (N), y:<dof> (m), optional load (N)")
    p.add_argument("--out", required=True, help="output modal-rom/1 JSON of the nonlinear ROM")
    p.add_argument("--method", default="output-error", choices=["output-error", "direct"],
                   help="output-error (default: displacement misfit, implicit Newton) or direct (papers' q = phi^+ x)")
    p.add_argument("--modes", type=int, nargs="+", default=None,
                   help="mode numbers of --model to keep, 1-based (default: all)")
    p.add_argument("--terms", nargs="+", default=["quadratic", "cubic"], choices=["quadratic", "cubic"],
                   help="nonlinear terms to fit (default: quadratic cubic)")
    p.add_argument("--regularisation", type=float, default=0.0,
                   help="weight of the zero-mean prior on the scaled coefficients (default 0; needed when the test "
                        "has fewer data than coefficients)")
    p.add_argument("--conservative", action="store_true", help="fit a potential (energy-conserving) form")
    p.add_argument("--sigma", type=float, default=None, help="measurement standard deviation (m) for the weights")
    p.add_argument("--plot", default=None, help="load-displacement PNG (default: --out with suffix .png)")
    p.add_argument("--overwrite", action="store_true", help="replace --out and the plot if they exist")


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import identification
    import rom
    import rom._files

    out = Path(args.out)
    plot = Path(args.plot) if args.plot else out.with_suffix(".png")
    from rom._files import OutputSet
    from rom.cli import say_replaced

    outs = OutputSet(files=[out, plot], overwrite=args.overwrite, manifest=Path(f"{out}.manifest.json"),
                     command="static")
    say_replaced(outs)
    model = rom.load_model(args.model)
    test = identification.read_static_test(args.static)
    modes = None
    if args.modes is not None:
        bad = [m for m in args.modes if not 1 <= m <= model.n_modes]
        if bad:
            raise ValueError(f"--modes must be mode numbers 1..{model.n_modes}, got {args.modes}")
        modes = [m - 1 for m in args.modes]
    kwargs = dict(terms=args.terms, modes=modes, regularisation=args.regularisation, conservative=args.conservative)
    if args.method == "output-error":
        kwargs["sigma"] = args.sigma
    with outs:  # all outputs or none
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fit = identification.fit_static(model, test, method=args.method, **kwargs)
        print(fit.report)
        for w in caught:
            if str(w.message) not in fit.warnings:
                print(f"warning: {' '.join(str(w.message).split())}")
        rom.save_model(out, fit.model, overwrite=args.overwrite)
        fig = identification.plot_static_fit(fit, title=f"{test.label or Path(args.static).name}: {args.method}")
        rom._files.save_figure(fig, plot, overwrite=args.overwrite)
        plt.close(fig)
    print(f"wrote {out} ({fit.model.n_modes} modes, RMS {fit.rms * 1e3:.4g} mm) and {plot}")
    return 0 if fit.solver.get("result") == "successful" else 1
