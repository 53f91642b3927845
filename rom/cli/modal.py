"""``python -m rom modal``: identify a linear modal model from measured FRFs."""

from __future__ import annotations

from pathlib import Path

from rom._files import atomic_write_text, save_figure

HELP = "identify natural frequencies, damping and mode shapes from FRFs (pLSCF + LSFD); writes a modal-rom/1 model"
EPILOG = """\
example (the shipped virtual modal test of the gear article, UFF 58; synthetic stand-in):
  python -m rom modal --frf rom/examples/landing_gear_modal_test.uff --out out/modal_example/gear_linear.json"""


def add_arguments(p):
    p.add_argument("--frf", nargs="+", required=True,
                   help="FRF file(s): .npz (freq, frf, outputs, inputs, kind) or .uff/.unv (dataset 58/58b); "
                        "several files (e.g. one per reference) are merged")
    p.add_argument("--out", required=True, help="output model JSON (modal-rom/1); figures and report go beside it")
    p.add_argument("--fmin", type=float, default=None, help="lower band limit, Hz (default: first line)")
    p.add_argument("--fmax", type=float, default=None, help="upper band limit, Hz (default: last line)")
    p.add_argument("--modes", type=int, default=None, help="keep the N most stable modes (default: automatic rule)")
    p.add_argument("--order-max", type=int, default=40, help="highest pLSCF model order (default 40)")
    p.add_argument("--select", type=float, nargs="*", default=None,
                   help="manual selection: approximate natural frequencies, Hz")
    p.add_argument("--kind", default=None, help="FRF kind for UFF files without an ordinate type")
    p.add_argument("--modes-uff", default=None,
                   help="also write the real modes as UFF (datasets 164, 2411 nodes, 82 trace line, 55 shapes)")
    p.add_argument("--coordinates", default=None,
                   help="CSV 'entity,x,y,z' (m) of the measurement points for --modes-uff "
                        "(default: a schematic line layout)")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")


def _read(path, kind):
    import rom
    from identification import read_uff_frf

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return rom.load_frf_npz(path)
    if suffix in (".uff", ".unv"):
        return read_uff_frf(path, kind=kind)
    raise ValueError(f"--frf {path}: unknown file type {suffix!r}; expected .npz, .uff or .unv")


def _read_coordinates(path) -> dict:
    """{entity: (x, y, z)} from a CSV with a header naming entity, x, y, z (m)."""
    import csv

    path = Path(path)
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    if not rows or not {"entity", "x", "y", "z"} <= set(rows[0]):
        raise ValueError(f"--coordinates {path}: expected a CSV with header columns entity,x,y,z (m)")
    try:
        return {r["entity"].strip(): (float(r["x"]), float(r["y"]), float(r["z"])) for r in rows}
    except (TypeError, ValueError) as exc:
        raise ValueError(f"--coordinates {path}: non-numeric coordinate ({exc})") from None


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import identification as ident
    import rom

    out = Path(args.out)
    stem = out.with_suffix("")
    paths = {
        "stab": Path(f"{stem}_stabilisation.png"),
        "fit": Path(f"{stem}_frf_fit.png"),
        "mac": Path(f"{stem}_mac.png"),
        "report": Path(f"{stem}_report.txt"),
    }
    from rom._files import OutputSet
    from rom.cli import say_replaced

    outs = OutputSet(files=[out, *paths.values()] + ([Path(args.modes_uff)] if args.modes_uff else []),
                     overwrite=args.overwrite, manifest=Path(f"{out}.manifest.json"), command="modal")
    say_replaced(outs)
    coordinates = _read_coordinates(args.coordinates) if args.coordinates else None
    frf = ident.merge_frf([_read(f, args.kind) for f in args.frf])
    if frf.units_note:
        print(f"units: {frf.units_note}")
    with outs:  # all outputs or none
        _identify_and_write(args, ident, rom, plt, frf, out, paths, coordinates)
    return 0


def _identify_and_write(args, ident, rom, plt, frf, out, paths, coordinates):
    meta = {"frf_files": [str(f) for f in args.frf]} | ({"frf_units": frf.units_note} if frf.units_note else {})
    res = ident.identify_modal(frf, args.fmin, args.fmax, n_modes=args.modes, order_max=args.order_max,
                               select_hz=args.select, meta=meta)
    rom.save_model(out, res.model, overwrite=args.overwrite)
    band = f"{res.options['fmin']:g}-{res.options['fmax']:g} Hz"
    fig = ident.plot_stabilisation(res.stabilisation, res.selected, title=f"pLSCF stabilisation, {band}")
    save_figure(fig, paths["stab"], overwrite=args.overwrite)
    fig2 = ident.plot_frf_fit(res.frf, res.synthesized, title=f"FRF fit, error {100 * res.fit_error:.2f} %")
    save_figure(fig2, paths["fit"], overwrite=args.overwrite)
    labels = [f"{f:.1f}" for f in res.frequencies_hz]
    fig3 = ident.plot_mac(res.real_shapes, labels_a=labels, labels_b=labels, title="auto-MAC of identified modes")
    save_figure(fig3, paths["mac"], overwrite=args.overwrite)
    plt.close("all")
    atomic_write_text(paths["report"], res.report, overwrite=args.overwrite)
    if args.modes_uff:
        ident.write_uff_modes(args.modes_uff, res, overwrite=args.overwrite, coordinates=coordinates)
    print(res.report, end="")
    print(f"wrote {out} ({res.n_modes} modes), {', '.join(str(p) for p in paths.values())}")
