"""``python -m rom sweep SPEC.json --out DIR [--overwrite] [--allow-failed SHARE]``: a parameter-uncertainty sweep.

SPEC format (JSON object, UTF-8 with or without BOM; unknown keys are errors; counts are JSON integers)::

    {
      "scenario": "drop",                 # "drop" (rom.drop_peak_outputs), "gust" (1-cosine gust),
                                          # "free" (ModalROM under a half-sine pulse),
                                          # "sdof-drop" (analytic SDOF drop stand-in)
      "model": "gear.json",               # optional modal-rom/1 file (drop: gear, gust: wing, free: any);
                                          # default: the synthetic stand-in of each scenario
      "case": "A",                        # drop: "A" | "B" | "C" (Table 4) or {"mass": kg, "height": m,
                                          #   "attitude_deg": deg}; sdof-drop: "A" | "B" | "C";
                                          # gust: {"gradient_length_m", "amplitude", "speed_m_s"}
      "settings": {"dt": 1e-3, "duration": 0.2},   # drop: rom.DropSettings fields (default: coarse sweep settings);
                                          # gust: rom.GustSetup fields (altitude_m, dt, lead_s, tail_s, duration_s)
      "options": {"force_dof": "wheel:z", "observe_dof": "wheel:z", "dt": 2.5e-4, "duration": 0.1,
                  "amplitude": 100.0, "pulse_duration": 0.01},   # free scenario only
      "base": {"rig.gear_mass": 6.0},     # optional: set nominal values by parameter path
      "distributions": {                  # parameter path -> distribution; a missing mean/median/bounds
                                          # is the nominal (base) value
        "case.mass":   {"type": "normal", "mean": 120.0, "std": 5.0},    # or "cv": 0.04
        "case.height": {"type": "lognormal", "cv": 0.1},                 # or "median", "sigma"
        "rig.tire.vertical_stiffness": {"type": "uniform", "rel": 0.1},  # or "low", "high"
        "rig.omega,rig.zeta": {"type": "mvn", "cov": [[...], ...]}       # or "cov_npy": "cov.npy";
                                          # joint normal over the flattened paths (identification covariance)
      },
      "n": 10000,                         # number of cases
      "outputs": ["peak_tire_force_n", "peak_acceleration_g"],   # default: all scalar outputs
      "chunk_size": 4096, "sampler": "random" | "lhs" | "sobol", "seed": 0,
      "thresholds": {"peak_tire_force_n": 5000.0},   # exceedance probability with a Wilson CI
      "percentiles": [1, 5, 50, 95, 99], "confidence": 0.95,
      "sensitivity": {"output": "peak_tire_force_n", "sobol_n": 256, "tornado": true, "local": true}
    }

Paths address nested fields: ``case.mass``, ``rig.omega[0]`` (one element),
``wing.zeta``.  Everything is checked before the first case runs (types,
bounds, output names of thresholds, percentiles and sensitivity).  Writes
``DIR/summary.json`` (statistics with confidence intervals, failed cases with
their parameters, timing, peak memory, the sensitivities),
``DIR/hist_<output>.png``, ``DIR/tornado_<output>.png`` and
``DIR/run_manifest.json`` together at the end, and the resumable chunk files
under ``DIR/chunks/`` as it goes.  Re-running an interrupted sweep with the same
SPEC continues it; the chunks carry a fingerprint of everything that determines
the numbers (the scenario's whole configuration and code, the parameters, n,
chunking, sampler, seed, outputs, the package version), so a changed setting is
refused instead of reusing old results.  ``--overwrite`` starts again: it
discards the earlier chunks and outputs and says so.  Exit 1 when more cases
fail than ``--allow-failed`` (a share, default 0) allows; the summary is written.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

HELP = "parameter-uncertainty sweep of a drop/gust/free scenario from a SPEC.json; statistics, sensitivities, figures"
DESCRIPTION = __doc__
EPILOG = ("exit codes: 0 success, 1 failed cases beyond --allow-failed (summary written), 2 bad SPEC or usage, "
          "130 interrupted\n\n"
          "example (64 drops of case A with the shipped gear ROM; the SPEC's model path is relative to the SPEC):\n"
          "  python -m rom sweep rom/examples/sweep_drop_A.json --out out/sweep_example")

SPEC_KEYS = {"scenario", "model", "case", "settings", "options", "base", "distributions", "n", "outputs", "chunk_size",
             "sampler", "seed", "thresholds", "percentiles", "confidence", "sensitivity", "comment"}
SCENARIOS = ("drop", "gust", "free", "sdof-drop")
STAND_IN = {
    "sdof-drop": "analytic SDOF drop stand-in (rom.sweep.sdof_drop_outputs), not the gear model",
    "drop": "synthetic stand-in gear ROM (rom.synthetic_gear_rom)",
    "gust": "synthetic stand-in wing ROM (rom.aero.standin_wing_rom)",
    "free": "synthetic 2-mode stand-in ROM (rom.sweep.default_free_model)",
}
FREE_OPTIONS = {"force_dof": "DOF name", "observe_dof": "DOF name", "dt": "s", "duration": "s", "substeps": "integer",
                "method": "cacciola-muscolino | etdrk4", "amplitude": "N", "pulse_duration": "s"}
DROP_CASE_KEYS = {"mass", "height", "attitude_deg", "forward_speed", "lift_factor", "name"}
GUST_CASE_KEYS = {"gradient_length_m", "amplitude", "speed_m_s"}
DIST_KEYS = {"normal": {"mean", "std", "cv"}, "lognormal": {"median", "sigma", "cv"}, "uniform": {"low", "high", "rel"},
             "mvn": {"mean", "cov", "cov_npy"}}


def add_arguments(p):
    p.add_argument("spec", help="SPEC.json (format above)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="start again: discard the chunks and outputs of an earlier sweep in --out (listed)")
    p.add_argument("--allow-failed", type=float, default=0.0, metavar="SHARE",
                   help="share of failed cases (0..1) that still counts as success (default 0: any failure exits 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


# -- strict SPEC validation: every message names the key and the expected form -------------------------------------
def _integer(value, key, low=1):
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"SPEC {key!r} must be an integer >= {low} (a JSON number without a fraction), got {value!r}")
    if value < low:
        raise ValueError(f"SPEC {key!r} must be an integer >= {low}, got {value}")
    return value


def _number(value, key, *, positive=False, nonneg=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"SPEC {key} must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise ValueError(f"SPEC {key} must be > 0, got {value}")
    if nonneg and not value >= 0:
        raise ValueError(f"SPEC {key} must be >= 0, got {value}")
    return float(value)


def _numbers(value, key, *, positive=False, nonneg=False):
    """A number or a (nested) list of numbers, e.g. a distribution parameter over a vector target."""
    if isinstance(value, list):
        if not value:
            raise ValueError(f"SPEC {key} must be a number or a non-empty list of numbers, got []")
        return [_numbers(v, f"{key}[{i}]", positive=positive, nonneg=nonneg) for i, v in enumerate(value)]
    return _number(value, key, positive=positive, nonneg=nonneg)


def _object(value, key):
    if not isinstance(value, dict):
        raise ValueError(f"SPEC {key!r} must be a JSON object, got {type(value).__name__} {value!r}")
    return value


def _string(value, key):
    if not isinstance(value, str) or not value:
        raise ValueError(f"SPEC {key} must be a non-empty string, got {value!r}")
    return value


def _strings(value, key):
    if not isinstance(value, list) or not value:  # a string is never split into characters
        raise ValueError(f"SPEC {key!r} must be a non-empty list of strings, got {value!r}")
    return [_string(v, f"{key}[{i}]") for i, v in enumerate(value)]


def _known(d, allowed, key):
    extra = set(d) - set(allowed)
    if extra:
        raise ValueError(f"SPEC {key} has unknown keys {sorted(extra)}; allowed {sorted(allowed)}")


def distribution_from_spec(path: str, d: dict, spec_dir: Path = Path(".")):
    import numpy as np

    from rom import sweep

    key = f"distributions[{path!r}]"
    if not isinstance(d, dict) or "type" not in d:
        raise ValueError(f"SPEC {key} must be an object with a 'type' ({', '.join(DIST_KEYS)}), got {d!r}")
    kind = d["type"]
    if kind not in DIST_KEYS:
        raise ValueError(f"SPEC {key}.type must be one of {sorted(DIST_KEYS)}, got {kind!r}")
    _known(set(d) - {"type"}, DIST_KEYS[kind], f"{key} ({kind})")
    positive = {"median", "sigma", "cv"} if kind == "lognormal" else set()
    nonneg = {"std", "cv", "rel"} if kind in ("normal", "uniform") else set()
    kw = {}
    for k, v in d.items():
        if k in ("type", "cov", "cov_npy"):
            continue
        kw[k] = _numbers(v, f"{key}.{k}", positive=k in positive, nonneg=k in nonneg)
    try:
        if kind == "normal":
            return sweep.Normal(kw.get("mean"), kw.get("std"), cv=kw.get("cv"))
        if kind == "lognormal":
            return sweep.LogNormal(kw.get("median"), kw.get("sigma"), cv=kw.get("cv"))
        if kind == "uniform":
            return sweep.Uniform(kw.get("low"), kw.get("high"), rel=kw.get("rel"))
        if "cov_npy" in d:
            cov_path = spec_dir / _string(d["cov_npy"], f"{key}.cov_npy")
            try:
                cov = np.load(cov_path, allow_pickle=False)
            except (OSError, ValueError) as exc:
                raise ValueError(f"{cov_path}: not a readable .npy array ({exc})") from None
        elif "cov" in d:
            cov = _numbers(d["cov"], f"{key}.cov")
        else:
            cov = None
        return sweep.MultivariateNormal(kw.get("mean"), cov)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"SPEC {key}: {exc}") from None


def scenario_from_spec(spec: dict, spec_dir: Path = Path(".")):
    """(scenario_fn, base, label) of a SPEC."""
    import rom
    from rom import sweep
    from rom.sweep import _paths

    name = spec["scenario"]
    if name not in SCENARIOS:
        raise ValueError(f"SPEC 'scenario' must be one of {SCENARIOS}, got {name!r}")
    model = None
    if spec.get("model") is not None:
        model = rom.load_model(spec_dir / _string(spec["model"], "'model'"))
    case = spec.get("case")
    settings = _object(spec["settings"], "settings") if spec.get("settings") is not None else None
    if settings is not None and name not in ("drop", "gust"):
        raise ValueError(f"SPEC 'settings' applies to the drop and gust scenarios, not {name!r} (free: 'options')")
    if spec.get("options") is not None and name != "free":
        raise ValueError(f"SPEC 'options' applies to the free scenario only, not {name!r}")
    try:
        if name == "sdof-drop":
            if case is not None and case not in ("A", "B", "C"):
                raise ValueError(f"SPEC 'case' of sdof-drop must be 'A', 'B' or 'C', got {case!r}")
            fn, base = sweep.sdof_drop_outputs, sweep.sdof_drop_base(case or "A")
        elif name == "drop":
            if isinstance(case, dict):
                _known(case, DROP_CASE_KEYS, "'case'")
                # a str name and float numbers: the keys (checked above) say which field takes which
                fields: dict[str, Any] = {k: (v if k == "name" else _number(v, f"'case.{k}'")) for k, v in case.items()}
                case = rom.DropCase(**fields)
            elif case is not None and case not in ("A", "B", "C"):
                raise ValueError(f"SPEC 'case' of drop must be 'A', 'B', 'C' or an object {sorted(DROP_CASE_KEYS)}, "
                                 f"got {case!r}")
            if settings is not None:
                for k, v in settings.items():
                    if not isinstance(v, (bool, int, float)):
                        raise ValueError(f"SPEC 'settings.{k}' must be a number or true/false, got {v!r}")
                try:
                    settings = rom.DropSettings(**settings)
                except TypeError as exc:
                    raise ValueError(f"SPEC 'settings': {exc} (rom.DropSettings fields)") from None
            fn, base = sweep.drop_scenario(model, case or "A", settings)
        elif name == "gust":
            case = _object(case, "case") if case is not None else {}
            _known(case, GUST_CASE_KEYS, "'case'")
            case = {k: _number(v, f"'case.{k}'", positive=k != "amplitude") for k, v in case.items()}
            setup = None
            if settings is not None:
                allowed = {"altitude_m", "dt", "lead_s", "tail_s", "duration_s"}
                _known(settings, allowed, "'settings' (gust)")
                # floats for the fields named in allowed (not for the aircraft, which takes no number)
                numbers: dict[str, Any] = {k: _number(v, f"'settings.{k}'", positive=k != "altitude_m")
                                           for k, v in settings.items()}
                setup = rom.GustSetup(**numbers)
            fn, base = sweep.gust_scenario(model, **case, setup=setup)
        else:
            opts = dict(_object(spec["options"], "options") if spec.get("options") is not None else {})
            _known(opts, FREE_OPTIONS, "'options'")
            for k in ("force_dof", "observe_dof", "method"):
                if k in opts:
                    _string(opts[k], f"'options.{k}'")
            for k in ("dt", "duration", "pulse_duration"):
                if k in opts:
                    opts[k] = _number(opts[k], f"'options.{k}'", positive=True)
            if "amplitude" in opts:
                opts["amplitude"] = _number(opts["amplitude"], "'options.amplitude'")
            if "substeps" in opts:
                opts["substeps"] = _integer(opts["substeps"], "options.substeps")
            model = model or sweep.default_free_model()
            amp, tp = opts.pop("amplitude", 100.0), opts.pop("pulse_duration", 0.01)
            fn = sweep.FreeScenario(model, **opts)
            base = sweep.FreeScenario.base(model, amp, tp)
    except TypeError as exc:
        raise ValueError(f"SPEC scenario {name!r}: {exc}") from None
    for path, value in (_object(spec["base"], "base") if spec.get("base") is not None else {}).items():
        value = _numbers(value, f"base[{path!r}]")
        try:
            base = _paths.set(base, _paths.Path(path), value)
        except (ValueError, TypeError, KeyError, IndexError) as exc:
            raise ValueError(f"SPEC base[{path!r}]: {exc}") from None
    label = STAND_IN[name] if (spec.get("model") is None or name == "sdof-drop") else f"model {spec['model']}"
    return fn, base, label


def check_spec(spec: dict) -> dict:
    """Types and bounds of every SPEC entry that needs no scenario; returns the normalised run settings."""
    unknown = set(spec) - SPEC_KEYS
    if unknown:
        raise ValueError(f"SPEC has unknown keys {sorted(unknown)}; allowed {sorted(SPEC_KEYS)}")
    for key in ("scenario", "distributions", "n"):
        if key not in spec:
            raise ValueError(f"SPEC needs {key!r}")
    if not isinstance(spec["distributions"], dict) or not spec["distributions"]:
        raise ValueError("SPEC 'distributions' must be a non-empty object {parameter path: distribution}")
    from rom.sweep import SAMPLERS

    sampler = spec.get("sampler", "random")
    if sampler not in SAMPLERS:
        raise ValueError(f"SPEC 'sampler' must be one of {list(SAMPLERS)}, got {sampler!r}")
    run = {"n": _integer(spec["n"], "n"), "chunk_size": _integer(spec.get("chunk_size", 4096), "chunk_size"),
           "seed": _integer(spec.get("seed", 0), "seed", low=0), "sampler": sampler,
           "outputs": _strings(spec["outputs"], "outputs") if spec.get("outputs") is not None else None}
    pct = spec.get("percentiles", [1, 5, 50, 95, 99])
    if not isinstance(pct, list) or not pct:
        raise ValueError(f"SPEC 'percentiles' must be a non-empty list of numbers in [0, 100], got {pct!r}")
    for i, q in enumerate(pct):
        if not 0 <= _number(q, f"'percentiles[{i}]'") <= 100:
            raise ValueError(f"SPEC 'percentiles[{i}]' must lie in [0, 100], got {q}")
    run["percentiles"] = tuple(pct)
    conf = _number(spec.get("confidence", 0.95), "'confidence'")
    if not 0 < conf < 1:
        raise ValueError(f"SPEC 'confidence' must lie in (0, 1), got {conf}")
    run["confidence"] = conf
    thresholds = _object(spec["thresholds"], "thresholds") if spec.get("thresholds") is not None else {}
    run["thresholds"] = {k: _number(v, f"'thresholds.{k}'") for k, v in thresholds.items()}
    sens = spec.get("sensitivity")
    if sens is not None:
        sens = _object(sens, "sensitivity")
        _known(sens, {"output", "sobol_n", "tornado", "local"}, "'sensitivity'")
        if "output" in sens:
            _string(sens["output"], "'sensitivity.output'")
        if sens.get("sobol_n") is not None:
            _integer(sens["sobol_n"], "sensitivity.sobol_n", low=2)
        for k in ("tornado", "local"):
            if k in sens and not isinstance(sens[k], bool):
                raise ValueError(f"SPEC 'sensitivity.{k}' must be true or false, got {sens[k]!r}")
    run["sensitivity"] = sens
    if "comment" in spec and not isinstance(spec["comment"], str):
        raise ValueError(f"SPEC 'comment' must be a string, got {spec['comment']!r}")
    return run


def _sensitivity_target(sens: dict, scalar: list):
    """The output a sensitivity block analyses: its 'output', by default the first scalar output (None if none)."""
    return sens.get("output", scalar[0] if scalar else None)


def _check_outputs(run: dict, available: dict) -> list:
    """Output names of the SPEC against what the scenario produces (before any case runs)."""
    names = sorted(available)
    outputs = run["outputs"] if run["outputs"] is not None else names
    bad = [k for k in outputs if k not in available]
    if bad:
        raise ValueError(f"SPEC 'outputs' {bad} are not produced by the scenario; it gives {names}")
    scalar = [k for k in outputs if available[k] == ()]
    bad = sorted(set(run["thresholds"]) - set(scalar))
    if bad:
        raise ValueError(f"SPEC 'thresholds' name {bad}, which are not scalar outputs of this sweep {scalar}")
    sens = run["sensitivity"]
    if sens:
        target = _sensitivity_target(sens, scalar)
        if target not in available or available[target] != ():
            raise ValueError(f"SPEC 'sensitivity.output' must be a scalar output of the scenario "
                             f"{[k for k in names if available[k] == ()]}, got {target!r}")
    return scalar


def prepare(spec: dict, spec_dir: Path = Path(".")):
    """Everything a SPEC determines, checked, before any case runs:
    (run settings, scenario_fn, base, label, distributions, ParameterSpace, scalar outputs)."""
    from rom import sweep
    from rom.sweep._runner import scenario_outputs

    if not isinstance(spec, dict):
        raise ValueError(f"SPEC must be a JSON object, got {type(spec).__name__}")
    run = check_spec(spec)
    fn, base, label = scenario_from_spec(spec, spec_dir)
    dists = {p: distribution_from_spec(p, d, spec_dir) for p, d in spec["distributions"].items()}
    try:
        space = sweep.ParameterSpace(base, dists)
    except (ValueError, TypeError, KeyError, IndexError) as exc:
        raise ValueError(f"SPEC 'distributions': {exc}") from None
    try:
        available = scenario_outputs(fn, space.base)
    except (ValueError, TypeError, KeyError, IndexError) as exc:
        raise ValueError(f"SPEC 'base' does not fit the scenario: {exc}") from None
    scalar = _check_outputs(run, available)
    return run, fn, space.base, label, dists, space, scalar


def run_spec(spec: dict, out: Path, overwrite: bool = False, progress: bool = True, spec_dir: Path = Path("."),
             allow_failed: float = 0.0) -> dict:
    import warnings

    import rom
    import rom._files
    from rom import sweep
    from rom._files import OutputSet

    if not isinstance(spec, dict):
        raise ValueError(f"SPEC must be a JSON object, got {type(spec).__name__}")
    if isinstance(allow_failed, bool) or not 0 <= float(allow_failed) <= 1:
        raise ValueError(f"--allow-failed must be a share in [0, 1], got {allow_failed!r}")
    run = check_spec(spec)
    out = Path(out)
    outs = OutputSet([out], overwrite=overwrite, manifest=out / "run_manifest.json", command="sweep",
                     exclude=[out / "chunks"])
    outs.plan(out / "summary.json")
    run, fn, base, label, dists, space, scalar = prepare(spec, spec_dir)
    sens = run["sensitivity"]
    # None without a sensitivity block; with one, prepare has checked that it names a scalar output
    target = _sensitivity_target(sens, scalar) if sens else None
    outs.plan(*[out / f"hist_{k}.png" for k in scalar])
    if sens and sens.get("tornado", True):
        outs.plan(out / f"tornado_{target}.png")
    if overwrite:
        _say_discarded(out, outs)
    with outs:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            res = sweep.run_sweep(fn, space.base, dists, run["n"], run["outputs"], run["chunk_size"],
                                  out_dir=out / "chunks", resume=not overwrite, progress=progress,
                                  sampler=run["sampler"], seed=run["seed"], overwrite=overwrite,
                                  scenario_name=spec["scenario"])
        for w in caught:
            print(f"warning: {' '.join(str(w.message).split())}")
        summary = {"format": "rom-sweep-summary/1", "scenario": spec["scenario"], "inputs": label, "spec": spec}
        summary.update(res.summary(run["thresholds"], run["percentiles"], run["confidence"]))
        summary["allowed_failed_share"] = float(allow_failed)
        summary["failed_share"] = res.n_failed / res.n
        summary["status"] = "ok" if res.n_failed <= allow_failed * res.n else "failed cases beyond the allowed share"
        scalar = [k for k in scalar if k in res.outputs]
        if res.n_failed < res.n:
            from matplotlib import pyplot as plt

            for k in scalar:
                fig = sweep.histogram_plot(res.values(k), threshold=run["thresholds"].get(k), label=k,
                                           title=f"{spec['scenario']}: {k}, {res.n - res.n_failed} cases ({label})")
                rom._files.save_figure(fig, out / f"hist_{k}.png", overwrite=overwrite)
                plt.close(fig)
        if target is not None and res.n_failed < res.n:  # (target is not None) == bool(sens)
            block = {"output": target, "regression": sweep.regression_sensitivities(res, target, space.groups)}
            if sens.get("local", True):
                block["local"] = sweep.local_sensitivities(fn, space.base, dists, target)
            if sens.get("tornado", True):
                t = block["tornado"] = sweep.tornado(fn, space.base, dists, target)
                from matplotlib import pyplot as plt

                fig = sweep.tornado_plot(t, title=f"{spec['scenario']}: {target} ({label})")
                rom._files.save_figure(fig, out / f"tornado_{target}.png", overwrite=overwrite)
                plt.close(fig)
            if sens.get("sobol_n"):
                block["sobol"] = sweep.sobol_indices(fn, space.base, dists, int(sens["sobol_n"]), target,
                                                     min(run["chunk_size"], 4096), progress=progress)
            summary["sensitivity"] = block
        rom._files.atomic_write_text(out / "summary.json", json.dumps(summary, indent=1, default=float) + "\n",
                              overwrite=overwrite)
    return summary


def _say_discarded(out: Path, outs) -> None:
    """--overwrite starts again: name what goes."""
    manifest = out / "chunks" / "manifest.json"
    n_chunks = len(list((out / "chunks").glob("chunk_*.npz"))) if (out / "chunks").is_dir() else 0
    old = outs.existing()
    if n_chunks or old or manifest.exists():
        names = ", ".join(p.name for p in old[:6]) + (" ..." if len(old) > 6 else "")
        print(f"--overwrite: starting again; discarding {n_chunks} chunk file(s) of the earlier sweep in "
              f"{out / 'chunks'}" + (f" and replacing {names}" if old else ""))


def run(args) -> int:
    from rom._io import read_json

    spec_path = Path(args.spec)
    spec = read_json(spec_path, "SPEC")
    if not isinstance(spec, dict):
        raise ValueError(f"{spec_path}: SPEC must be a JSON object, got {type(spec).__name__}")
    out = Path(args.out)
    try:
        s = run_spec(spec, out, args.overwrite, not args.no_progress, spec_path.parent, args.allow_failed)
    except ValueError as exc:
        raise ValueError(f"{spec_path}: {exc}") from None
    print(f"{s['cases']} cases, {s['failed']} failed, {s['cases_per_second']:.1f} cases/s, "
          f"peak memory {s['peak_memory_mb']:.0f} MiB; wrote {out / 'summary.json'}")
    for k, st in s["statistics"].items():
        p99 = st["percentiles"].get("p99")
        print(f"  {k}: mean {st['mean']['value']:.6g} [{st['mean']['low']:.6g}, {st['mean']['high']:.6g}]"
              + (f", p99 {p99['value']:.6g} [{p99['low']:.6g}, {p99['high']:.6g}]" if p99 else ""))
    if s["status"] != "ok":
        import sys

        print(f"error: {s['failed']} of {s['cases']} cases failed ({100 * s['failed_share']:.3g} %), more than "
              f"--allow-failed {args.allow_failed:g} allows; see failed_cases in {out / 'summary.json'}",
              file=sys.stderr)
        return 1
    return 0
