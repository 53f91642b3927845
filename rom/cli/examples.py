"""``python -m rom examples --out DIR``: regenerate the example models and data shipped in ``rom/examples``.

It runs the main job's own stages (``rom.cli.stages``: ``articles``, ``modal_identification``,
``static_identification``; full size, as ``python -m rom reproduce`` without ``--quick``) and takes
from them, unchanged, what the drop, flight and gust stages fly:

* ``landing_gear_rom.json``: ``ctx.artifacts["landing_gear_table2_rom"]`` (the Table 2 ROM,
  compression reading, admissible-potential fit, on the modes identified from the virtual modal
  test) with the modal participation of the virtual article added by
  :func:`rom.participation_from_article`, as the drop stage does before flying it;
* ``wing_rom.json``: ``ctx.artifacts["wing_rom"]`` (Table 3 fit with the dominant-mode prior);
* ``landing_gear_table2_static_test.csv``: seed 000 Table 2 in the compression reading (the
  test the gear ROM is fitted to), written by :func:`identification.write_static_test`;
* ``landing_gear_modal_test.uff``: a small virtual modal test of the calibrated gear article
  (:data:`FRF_OUTPUTS` x the first reference the modal stage picks, :data:`FRF_DF_HZ` lines up to
  :data:`FRF_FMAX_HZ`, 1 % noise, seed 0), written by :func:`identification.write_uff_frf`;
* ``landing_gear_drop_A_recording.csv``: case A (Table 4) dropped with the shipped gear ROM
  (:data:`DROP_SETTINGS`), written by :func:`rom.write_recording`;
* ``sweep_drop_A.json``: :data:`SWEEP_SPEC`;
* ``diagnosis_model.json``, ``diagnosis_train_recording.csv``, ``diagnosis_validation_recording.csv``:
  the diagnosis stage's concealed case (:data:`DIAGNOSIS_CASE`, synthetic stand-in);
* ``index.json``: per file its kind, reader and provenance.

Each file states its provenance inside it.  ``tests/test_examples.py`` (slow) regenerates the
files and compares them with the shipped ones.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

HELP = "regenerate the example models and data shipped in rom/examples (runs the main job's identification)"
EPILOG = """\
Runs the articles, modal-identification and static-identification stages of `reproduce` (full size; 47 min
measured on a 2-core machine shared with other jobs, 23 min of it the admissible Table 2 fits), then writes
the example files and index.json to --out.
The shipped copies are in rom/examples/ (rom.examples.path(name) gives their installed location).

example:
  python -m rom examples --out out/examples_regenerated"""

STAGES = ("articles", "modal_identification", "static_identification")
FRF_OUTPUTS = ("wheel:z", "wheel:y", "wheel:x")
"""Response DOFs of the shipped FRF file (plus the reference, when it is another DOF)."""
FRF_FMAX_HZ = 160.0  # seed 000 Table 1 modes 1-4 (34.1, 78.5, 84.0, 137.8 Hz) lie below
FRF_DF_HZ = 0.5
FRF_NOISE, FRF_ZETA, FRF_SEED = 0.01, 0.02, 0  # the modal-identification stage's noise and damping
DROP_CASE = "A"
DROP_SETTINGS = {"duration": 0.25, "dt": 1e-4, "save_every": 5}  # 0.5 ms samples
"""rom.DropSettings of the shipped drop recording (the full job's dt; a quarter second from touchdown)."""

REGENERATE = "python -m rom examples --out DIR"
SYNTHETIC = "SYNTHETIC STAND-IN"
PUBLISHED = "PUBLISHED TABLE"


def add_arguments(p):
    p.add_argument("--out", required=True, help="output folder (new or empty; --overwrite replaces our files)")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs in --out")


def run_stages(log=print):
    """Run :data:`STAGES` of the main job (full size) in a scratch folder; returns their ``ctx.artifacts``."""
    import importlib

    from rom.cli.reproduce import Context

    with tempfile.TemporaryDirectory(prefix="rom-examples-") as tmp:
        ctx = Context(out=Path(tmp), quick=False)
        for name in STAGES:
            mod = importlib.import_module(f"rom.cli.stages.{name}")
            t0 = time.perf_counter()
            log(f"stage {name}: {mod.TITLE}")
            mod.run(ctx)
            log(f"stage {name}: done in {time.perf_counter() - t0:.1f} s")
    return ctx.artifacts


def _need(artifacts, key, what):
    if artifacts.get(key) is None:
        raise RuntimeError(f"the {what} ({key!r}) was not produced by the stages {STAGES}; see the log above")
    return artifacts[key]


def gear_rom(artifacts):
    """The gear ROM the drop stage flies: the Table 2 (compression) ROM plus the article's participation."""
    import rom

    model = _need(artifacts, "landing_gear_table2_rom", "Table 2 gear ROM")
    article = _need(artifacts, "landing_gear_article", "virtual landing-gear article")
    if "participation_z" not in model.meta:
        model = model.with_meta(**rom.participation_from_article(article, model))
    text = (f"{SYNTHETIC} linear part, {PUBLISHED} nonlinear stiffness. The landing-gear ROM that the drop "
            "stage of `python -m rom reproduce` (full run) flies: nonlinear modal stiffness fitted to seed 000 "
            "Table 2 (published static test, compression reading) by identification.fit_static_admissible "
            "(identification.identify_gear_table2), on the in-plane modes identified "
            "(pLSCF + LSFD) from the virtual modal test of the calibrated synthetic stand-in FE article "
            "(rom.articles; the papers publish no mode shapes); modal participation and gear mass from that "
            f"article (rom.participation_from_article). Produced by `{REGENERATE}`.")
    return model.with_meta(provenance=text, example="gear", synthetic_stand_in_linear_part=True)


def wing_rom(artifacts):
    """The wing ROM the flight and gust stages fly (``ctx.artifacts["wing_rom"]``)."""
    model = _need(artifacts, "wing_rom", "identified wing ROM")
    text = (f"{SYNTHETIC} linear part, {PUBLISHED} nonlinear stiffness. The wing ROM that the flight and gust "
            "stages of `python -m rom reproduce` (full run) fly: modes 1-4 identified from the virtual modal test "
            "of the calibrated synthetic stand-in wing article at tip:z and area1..6:z, with nose-up twist rows "
            "tip:ry and area1..6:ry measured from its leading/trailing-edge sensor pairs, nonlinear stiffness "
            "fitted to seed 001 Table 3 (published static test; the six-area load shares are a stand-in) by "
            "identification.identify_wing_admissible (conservative potential, tangent positive definite within "
            f"+-4 g, order by AICc). Produced by `{REGENERATE}`.")
    return model.with_meta(provenance=text, example="wing", synthetic_stand_in_linear_part=True)


def static_test():
    """Seed 000 Table 2 in the compression reading (what the gear ROM is fitted to), with its provenance."""
    import identification
    test = identification.landing_gear_table_test("compression")
    comments = [f"{PUBLISHED}: seed 000 Table 2 (static test of the landing gear, loads in N, displacements "
                "converted from mm to m), unchanged numbers",
                "compression reading: the published downward load and displacement read as +z (toward the "
                "fuselage, as the ground loads the gear in a drop); see identification.TABLE2_READINGS",
                f"produced by `{REGENERATE}` (identification.write_static_test)"]
    return identification.StaticTest(test.loads, test.displacements, test.total_load,
                                      comments + list(test.comments), test.label)


def modal_test(artifacts):
    """The small virtual modal test of the gear article shipped as UFF 58 (receptance, SI)."""
    from rom.cli.stages.modal_identification import _translations, choose_references

    article = _need(artifacts, "landing_gear_article", "virtual landing-gear article")
    outputs = _translations(article)
    n = int(np.sum(np.asarray(article.frequencies_hz(8)) < 500.0))
    ref = choose_references(np.asarray(article.modal_rom(n, outputs).phi), outputs)[0]
    outs = list(dict.fromkeys(list(FRF_OUTPUTS) + [ref]))
    return article.modal_test(outs, [ref], fmax=FRF_FMAX_HZ, df=FRF_DF_HZ, noise=FRF_NOISE, zeta=FRF_ZETA,
                              seed=FRF_SEED)


FRF_COMMENT = "SYNTHETIC STAND-IN virtual modal test of rom.articles gear"


def drop_recording(gear):
    """Case A dropped with the shipped gear ROM, as a Recording (tire force, gear deflection, mass motion)."""
    import rom

    case = rom.PAPER_DROP_CASES[DROP_CASE]
    settings = rom.DropSettings(**DROP_SETTINGS)
    res = rom.drop_test(gear, [case], settings=settings, check=False)
    from rom._drop import index_result

    r = index_result(res, 0)
    if not bool(r.succeeded):
        raise RuntimeError(f"the drop of case {DROP_CASE} failed ({r.result}); no recording written")
    arr = lambda x: np.asarray(x, float)  # noqa: E731
    lateral = float(np.max(np.abs(arr(r.tire_lateral_force))))
    comments = [
        f"{SYNTHETIC}: a virtual drop, not a measurement. Case {DROP_CASE} of seed 000 Table 4 "
        f"(mass {case.mass} kg, height {case.height} m, attitude {case.attitude_deg} deg) dropped with the shipped "
        "gear ROM (rom/examples/landing_gear_rom.json) on the seed's rig and tire (rom.drop_test, "
        f"DropSettings(duration={settings.duration}, dt={settings.dt}, save_every={settings.save_every})); "
        "noise-free. t = 0 at touchdown.",
        "u:wheel:z tire normal (vertical ground) force on the wheel, N; y:wheel:z gear deflection (the wheel's "
        "motion relative to the equivalent mass, the ROM's wheel:z, positive compressing), m; y:mass:z / "
        "v:mass:z / a:mass:z displacement (0 at touchdown, up positive), velocity and kinematic acceleration of "
        "the equivalent mass (free fall reads -9.80665 m/s^2; an accelerometer on the mass reads a + g). "
        f"Largest lateral tire force {lateral:.3g} N (not recorded). The ROM alone under u:wheel:z does not "
        "reproduce y:wheel:z: in the drop the mass's acceleration also loads the gear (modal participation).",
        f"produced by `{REGENERATE}` (rom.write_recording)",
    ]
    return rom.Recording(
        arr(r.t),
        inputs={"wheel:z": arr(r.tire_normal_force)},
        outputs={"wheel:z": arr(r.gear_deflection), "mass:z": arr(r.mass_displacement)},
        velocities={"mass:z": arr(r.mass_velocity)},
        accelerations={"mass:z": arr(r.mass_acceleration)},
        comments=comments,
    )


DIAGNOSIS_CASE = {"seed": 3, "law": "cubic_stiffness", "n_modes": 2, "n_samples": 1500}
"""identification.concealed_case arguments: the reproduce job's diagnosis stage (--quick size)."""

SWEEP_SPEC = {
    "comment": "Example sweep: case A (seed 000 Table 4) with the shipped gear ROM; drop mass and height uncertain "
               "(assumed spreads, not from the papers). Model path relative to this file.",
    "scenario": "drop", "model": "landing_gear_rom.json", "case": "A",
    "distributions": {"case.mass": {"type": "normal", "cv": 0.04}, "case.height": {"type": "lognormal", "cv": 0.1}},
    "n": 64, "seed": 0, "outputs": ["peak_tire_force_n", "peak_acceleration_g"],
    "thresholds": {"peak_tire_force_n": 5000.0},
}
"""The shipped sweep SPEC (``python -m rom sweep rom/examples/sweep_drop_A.json --out DIR``)."""


def diagnosis_case():
    """(linear model, training recording, held-out recording) of the diagnosis example, with provenance."""
    import identification
    import rom

    case = identification.concealed_case(**DIAGNOSIS_CASE)
    what = (f"{SYNTHETIC}: identification.concealed_case({', '.join(f'{k}={v!r}' for k, v in DIAGNOSIS_CASE.items())}),"
            " the case of the reproduce job's diagnosis stage (--quick size): a random 2-mode structure")
    truth = (f"the recordings hide a {case['law']} at {case['dof']} with parameters "
             f"{ {k: float(v) for k, v in case['parameters'].items()} }, noise {100 * case['noise']:.3g} % of each "
             "channel's RMS; the model is the linear structure without it")
    model = case["model"].with_meta(provenance=f"{what}; {truth}. Produced by `{REGENERATE}`.",
                                    example="diagnosis_model", stand_in=True)

    def labelled(rec, role):
        return rom.Recording(rec.t, rec.inputs, rec.outputs, rec.velocities, rec.accelerations,
                             [f"{what}; {role} recording; {truth}", *rec.comments,
                              f"produced by `{REGENERATE}` (rom.write_recording)"])

    return model, labelled(case["train"][0], "training (stepped sine)"), labelled(case["validation"][0], "held-out")


def _index(gear, wing, test, frf, rec, diag) -> dict:
    from rom.examples import FILES

    frf_text = (f"{SYNTHETIC}: receptance FRFs (m/N, SI; dataset 164 states SI) of a virtual modal test of the "
                "calibrated synthetic stand-in landing-gear FE article (rom.articles, calibrated by the articles "
                f"stage): outputs {list(frf.outputs)}, reference {list(frf.inputs)}, {frf.freq.size} lines "
                f"{frf.freq[0]:g}..{frf.freq[-1]:g} Hz (df {FRF_DF_HZ} Hz), modal damping {FRF_ZETA}, multiplicative "
                f"complex noise {FRF_NOISE} (seed {FRF_SEED}). Produced by `{REGENERATE}` "
                "(identification.write_uff_frf).")
    entries = {
        "gear": {"kind": "modal-rom/1 model", "reader": "rom.load_model / rom.load_augmented",
                 "synthetic": True, "provenance": gear.meta["provenance"]},
        "wing": {"kind": "modal-rom/1 model", "reader": "rom.load_model", "synthetic": True,
                 "provenance": wing.meta["provenance"]},
        "static_test": {"kind": "static-test CSV", "reader": "identification.read_static_test", "synthetic": False,
                        "provenance": " ".join(test.comments[:3])},
        "frf": {"kind": "UFF 58 FRFs", "reader": "identification.read_uff_frf", "synthetic": True,
                "provenance": frf_text},
        "drop": {"kind": "recording CSV", "reader": "rom.read_recording", "synthetic": True,
                 "provenance": " ".join(rec.comments)},
        "sweep_spec": {"kind": "sweep SPEC JSON", "reader": "python -m rom sweep", "synthetic": False,
                       "provenance": f"{SWEEP_SPEC['comment']} Written by `{REGENERATE}`."},
        "diagnosis_model": {"kind": "modal-rom/1 model", "reader": "rom.load_model", "synthetic": True,
                            "provenance": diag[0].meta["provenance"]},
        "diagnosis_train": {"kind": "recording CSV", "reader": "rom.read_recording", "synthetic": True,
                            "provenance": " ".join(diag[1].comments)},
        "diagnosis_validation": {"kind": "recording CSV", "reader": "rom.read_recording", "synthetic": True,
                                 "provenance": " ".join(diag[2].comments)},
    }
    for name, e in entries.items():
        e["file"] = FILES[name]
    return {"format": "rom-examples/1", "regenerate": REGENERATE, "examples": entries}


def run(args) -> int:
    import identification
    import rom
    from rom._files import OutputSet, atomic_write_text
    from rom.cli import say_replaced
    from rom.examples import FILES, INDEX

    out = Path(args.out)
    outs = OutputSet([out], overwrite=args.overwrite, manifest=out / "run_manifest.json", command="examples")
    outs.plan(*[out / f for f in FILES.values()], out / INDEX)
    say_replaced(outs)
    t0 = time.perf_counter()
    artifacts = run_stages(log=lambda m: print(f"  {m}", flush=True))
    gear, wing = gear_rom(artifacts), wing_rom(artifacts)
    test, frf = static_test(), modal_test(artifacts)
    rec = drop_recording(gear)
    diag = diagnosis_case()
    index = _index(gear, wing, test, frf, rec, diag)
    with outs:
        rom.save_model(out / FILES["gear"], gear, overwrite=args.overwrite)
        rom.save_model(out / FILES["wing"], wing, overwrite=args.overwrite)
        identification.write_static_test(out / FILES["static_test"], test, overwrite=args.overwrite)
        identification.write_uff_frf(out / FILES["frf"], frf, overwrite=args.overwrite, comment=FRF_COMMENT)
        rom.write_recording(out / FILES["drop"], rec, overwrite=args.overwrite)
        atomic_write_text(out / FILES["sweep_spec"], json.dumps(SWEEP_SPEC, indent=1) + "\n",
                          overwrite=args.overwrite)
        rom.save_model(out / FILES["diagnosis_model"], diag[0], overwrite=args.overwrite)
        rom.write_recording(out / FILES["diagnosis_train"], diag[1], overwrite=args.overwrite)
        rom.write_recording(out / FILES["diagnosis_validation"], diag[2], overwrite=args.overwrite)
        atomic_write_text(out / INDEX, json.dumps(index, indent=1) + "\n", overwrite=args.overwrite)
    for name, f in FILES.items():
        print(f"{name}: {out / f}")
    print(f"wrote {len(FILES) + 1} example files to {out} in {time.perf_counter() - t0:.1f} s")
    return 0
