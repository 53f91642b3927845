"""Concealed-effect benchmark for the discrepancy diagnosis (issue 8).

Synthetic stand-in recordings: random modal structures (1-4 modes, one more
DOF than modes), a truth = the given linear model + ONE extra force law (each
reserved name, at a random DOF, random size) or nothing (controls), noise
0.5-2 %, stepped-amplitude + broadband training recordings and a held-out
stepped recording.  The diagnosis is not told which.  Reported: confusion
matrix, top-1 share, located DOF, parameter errors, validation NRMSE
before/after, and the share of false alarms on the controls.

Peer: the SINDy-style proposal alone (sparse regression of the Masri-Caughey
restoring force at the DOF it locates), i.e. an equation-error verdict without
refitting through the simulation -- run in the same process on the same cases.

    python benchmarks/concealed.py [--quick] [--cases-per-law N] [--controls N] [--spread-dofs]
    python benchmarks/concealed.py --speed [--warm] # 60 000 samples, 3 channels, whole library (<= 90 s)
    python benchmarks/concealed.py --campaign [--quick] [--cases N] [--samples N]  # issue 20 categories (below)

``--campaign`` runs the categories of a test campaign instead (concealed_campaign.json):
two effects at two DOFs, accelerometer-only recordings, 3-5 % noise, hysteresis
(a Bouc-Wen joint from ``hysteretic_case``, simulated by its own RK4) diagnosed with the
whole library (``hysteresis``: bouc_wen must be named) and the same kind of case
diagnosed with the library WITHOUT bouc_wen (``out_of_vocabulary``: the effect is
then outside the vocabulary and must be flagged ``explained: false``), and controls
(displacement and accelerometer).  Reported per category: both effects named,
top-1 share (accelerometer-only against displacement), hysteresis named,
out-of-vocabulary cases flagged ``explained: false``, false alarms, residual over noise.
    python benchmarks/concealed.py --resummarise FILE.json

Writes benchmarks/results/concealed.json (or concealed_quick.json with --quick),
rewritten after every case (``complete`` false until the run ends).  The
committed results: ``--cases-per-law 3 --controls 8 --spread-dofs``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import identification  # noqa: E402
import rom  # noqa: E402
from identification import _diagnosis_views as views  # noqa: E402
from rom._files import atomic_write_text  # noqa: E402

rom.configure()  # float64, one CPU device per core

LAWS = identification.FITTED_LAWS
LAWS_WITHOUT_HYSTERESIS = tuple(law for law in LAWS if law != "bouc_wen")  # out-of-vocabulary category


def diagnose_case(case, laws=LAWS):
    """(diagnosis or None, error message or None, seconds): a failing case is reported, the sweep goes on."""
    t0 = time.perf_counter()
    try:
        diag = identification.diagnose(case["train"], case["validation"], case["model"], laws=laws, progress=None,
                                       synthetic=True)
        err = None
    except Exception as exc:
        diag, err = None, f"{type(exc).__name__}: {exc}"
    return diag, err, time.perf_counter() - t0


def peer_sindy(case):
    """Equation-error verdict: restoring force at the DOF with the largest explained share -> SINDy."""
    t0 = time.perf_counter()
    rec = case["train"][0]
    model = case["model"]
    y = np.column_stack([rec.outputs[d] for d in model.dofs])
    rf = views.restoring_force(model, y, rec.force_matrix(model.dofs), rec.dt)
    dof = max(rf, key=lambda d: rf[d]["explained"])
    prop = views.sindy_proposal(rf[dof])
    # the peer's own significance rule: restoring-force RMS above 3x that implied by the noise floor
    name = prop[0][0] if prop else "none"
    return name, dof, time.perf_counter() - t0


def speed_check(args):
    """Issue 20 point 8: a 60 000-sample recording with 3 channels against the whole library, target <= 90 s.

    Synthetic stand-in: a 2-mode, 3-DOF structure, displacement measured at its 3 DOFs (3 channels),
    one stepped training recording of 60 000 samples and a held-out one of 15 000, Coulomb friction
    concealed.  Reported: wall and process CPU time of ``diagnose`` alone, the load average (the
    machine may be shared), the stage timings.
    """
    n_modes = 2
    case = identification.concealed_case(77, "coulomb_friction", n_modes=n_modes, n_samples=60000, single=True)
    rec = case["train"][0]
    n_channels = len(rec.outputs) + len(rec.velocities) + len(rec.accelerations)
    print(f"speed check: {rec.t.size} samples, {n_channels} channels, {case['model'].n_dofs} DOFs, "
          f"{case['n_modes']} modes, {len(LAWS)} laws; concealed coulomb_friction at {case['dof']}", flush=True)
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    c0 = time.process_time()
    diag = identification.diagnose(case["train"], case["validation"], case["model"], synthetic=True)
    secs = time.perf_counter() - t0
    cpu = time.process_time() - c0
    warm = None
    if args.warm:  # the same diagnosis again in this process: every compiled program is reused
        t1, c1 = time.perf_counter(), time.process_time()
        again = identification.diagnose(case["train"], case["validation"], case["model"], synthetic=True,
                                        progress=None)
        warm = {"seconds": time.perf_counter() - t1, "cpu_seconds": time.process_time() - c1,
                "timings": again.timings, "named": again.named,
                "same_result": bool(again.named == diag.named and again.augmented_fit.chi2_train
                                    == diag.augmented_fit.chi2_train)}
        print(f"warm (compiled) run: {warm['seconds']:.1f} s wall, {warm['cpu_seconds']:.1f} s CPU; "
              f"timings {again.timings}")
    top = diag.missing_physics[0] if diag.missing_physics else None
    print(f"named {diag.named}" + (f" at {top.dof} {top.parameters} (truth {case['dof']} {case['parameters']})"
                                   if top else "") + f"; {secs:.1f} s wall, {cpu:.1f} s CPU (target <= 90 s); "
          f"load average {os.getloadavg()}; timings {diag.timings}")
    out = {"benchmark": "concealed-speed", "data": "synthetic stand-in recording",
           "samples": int(rec.t.size), "channels": n_channels, "n_modes": n_modes,
           "seconds": secs, "cpu_seconds": cpu, "target_seconds": 90,
           "within_target": bool(secs <= 90),
           "named": diag.named, "expected": "coulomb_friction", "named_dof": top.dof if top else None,
           "expected_dof": case["dof"], "parameters": top.parameters if top else {},
           "truth_parameters": case["parameters"], "explained": diag.explained,
           "residual_over_noise": diag.residual_over_noise,
           "nrmse_validation_before": diag.baseline_fit.nrmse_validation,
           "nrmse_validation_after": diag.augmented_fit.nrmse_validation,
           "timings": diag.timings, "ratios": {},
           "warm_run": warm, "load_average_before": load_before, "load_average": os.getloadavg(),
           "devices": len(jax.local_devices()),
           "note": "wall and process CPU (user+sys of this process, all threads) for diagnose() alone, cold: "
                   "the XLA compilation of the fits is included (no persistent compilation cache); warm_run "
                   "(--warm): the same diagnosis again in the same process, compiled programs reused; the "
                   "lanes of each fit are split over one CPU device per core, so CPU time can exceed wall "
                   "time; on a shared machine (load average above the core count) the wall time is longer "
                   "than on an idle one",
           "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count()}}
    path = Path(args.out) if args.out else Path(__file__).parent / "results" / "concealed_speed.json"
    atomic_write_text(path, json.dumps(out, indent=1, default=float) + "\n", overwrite=True)
    print(f"wrote {path}")
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one case per law + 2 controls, 2-mode systems, short records")
    ap.add_argument("--cases-per-law", type=int, default=None)
    ap.add_argument("--controls", type=int, default=None)
    ap.add_argument("--samples", type=int, default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--spread-dofs", action="store_true",
                    help="put the r-th case of each law at DOF number r + (law number) instead of a random DOF")
    ap.add_argument("--speed", action="store_true",
                    help="only the speed check: one 60 000-sample, 3-channel recording against the whole library")
    ap.add_argument("--warm", action="store_true",
                    help="--speed: also time a second, compiled (warm) diagnosis of the same recording")
    ap.add_argument("--resummarise", metavar="JSON", default=None,
                    help="recompute the summary of an existing results file from its cases (no diagnosis run)")
    ap.add_argument("--campaign", action="store_true",
                    help="the test-campaign categories (two effects, accelerometers, 3-5 %% noise, out of vocabulary)")
    ap.add_argument("--cases", type=int, default=None, help="--campaign: cases per category")
    args = ap.parse_args(argv)
    if args.campaign:
        return campaign(args)
    if args.speed:
        return speed_check(args)
    if args.resummarise:
        old = json.loads(Path(args.resummarise).read_text())
        for k, v in old.get("settings", {}).items():
            setattr(args, k, v)
        args.quick, args.out = old.get("quick", False), args.resummarise
        summary, _, path = _write(args, old["cases"], old.get("cases_planned", len(old["cases"])),
                                  old["seconds_total"], final=old.get("complete", True))
        for k, v in summary.items():
            print(f"{k:<30s} {v}")
        print(f"rewrote {path}")
        return 0
    per_law = args.cases_per_law or (1 if args.quick else 2)
    n_controls = args.controls if args.controls is not None else (2 if args.quick else 6)
    n_samples = args.samples or (3000 if args.quick else 4000)
    cases = []
    seed = 1000
    for j, law in enumerate(LAWS):
        for r in range(per_law):
            cases.append((law, seed, r + j if args.spread_dofs else None))
            seed += 1
    for _ in range(n_controls):
        cases.append(("none", seed, None))
        seed += 1
    # run round by round (every law, then some controls), so a run cut short still covers every law
    effect = [c for c in cases if c[0] != "none"]
    ctrl = [c for c in cases if c[0] == "none"]
    order = []
    for r in range(per_law):
        order += effect[r::per_law]
        order += ctrl[r * n_controls // per_law:(r + 1) * n_controls // per_law]
    cases = order + [c for c in ctrl if c not in order]
    args.cases_per_law, args.controls, args.samples = per_law, n_controls, n_samples
    rows = []
    t_all = time.perf_counter()
    for i, (law, s, dof_index) in enumerate(cases, 1):
        case = identification.concealed_case(s, law, n_modes=2 if args.quick else None, n_samples=n_samples,
                                             dof_index=dof_index)
        diag, err, ours_s = diagnose_case(case)
        peer_name, peer_dof, peer_s = peer_sindy(case)
        row = {"law": law, "seed": s, "n_modes": case["n_modes"], "n_dofs": case["model"].n_dofs,
               "noise": case["noise"], "dof": case["dof"], "truth": case["parameters"], "seconds": ours_s,
               "peer_named": peer_name, "peer_dof": peer_dof, "peer_seconds": peer_s, "error": err}
        if diag is not None:
            top = diag.missing_physics[0] if diag.missing_physics else None
            row.update(named=diag.named, named_dof=top.dof if top else None,
                       parameters=top.parameters if top else {},
                       nrmse_before=diag.baseline_fit.nrmse_validation, nrmse_after=diag.augmented_fit.nrmse_validation,
                       noise_floor=diag.noise_floor)
            if top and top.name == law and law != "none":
                row["parameter_rel_error"] = {
                    k: abs(top.parameters[k] - v) / abs(v) for k, v in case["parameters"].items()
                }
        else:
            row.update(named="error", named_dof=None, parameters={}, nrmse_before=None, nrmse_after=None)
        rows.append(row)
        ok = "ok " if row["named"] == law else "MISS"
        _write(args, rows, len(cases), time.perf_counter() - t_all, final=False)
        print(f"[{i:2d}/{len(cases)}] {ok} truth {law:<20s} at {case['dof']!s:<7s} -> {row['named']:<20s} "
              f"at {row['named_dof']!s:<7s} NRMSE {row['nrmse_before'] or float('nan'):.3g} -> "
              f"{row['nrmse_after'] or float('nan'):.3g}  ({ours_s:.1f} s; peer says {peer_name})", flush=True)
    total = time.perf_counter() - t_all
    summary, confusion, path = _write(args, rows, len(cases), total, final=True)
    names = list(LAWS) + ["none"]
    print("\nconfusion matrix (rows: truth, columns: named)")
    short = {n: n.split("_")[0][:6] + ("_" + n.split("_")[1][:3] if "_" in n else "") for n in names}
    print(" " * 22 + " ".join(f"{short[n]:>10s}" for n in names))
    for t in names:
        print(f"{t:<22s}" + " ".join(f"{confusion[t][p]:>10d}" for p in names))
    for k, v in summary.items():
        print(f"{k:<30s} {v}")
    print(f"total {total:.1f} s")
    print(f"wrote {path}")
    return 0


PAIRS = [("cubic_stiffness", "viscous_damping"), ("coulomb_friction", "linear_stiffness"),
         ("bilinear_stiffness", "quadratic_damping"), ("mass_change", "cubic_stiffness")]
SINGLE = ["cubic_stiffness", "coulomb_friction", "viscous_damping", "bilinear_stiffness", "linear_stiffness",
          "quadratic_damping", "mass_change", "quadratic_stiffness"]


def _campaign_cases(n, quick, n_samples=None):
    """(category, builder) pairs; every builder returns a case dict with ``expected`` (law, dof) pairs."""
    n_samples = n_samples or (3000 if quick else 4000)
    modes = 2 if quick else None
    out = []
    seed = 5000
    for i in range(n):
        a, b = PAIRS[i % len(PAIRS)]
        out.append(("two_effect", dict(seed=seed, law=a, second=b, n_modes=modes or 2, n_samples=n_samples)))
        seed += 1
    for i in range(n):
        law = SINGLE[i % len(SINGLE)]
        out.append(("displacement", dict(seed=seed, law=law, n_modes=modes, n_samples=n_samples)))
        out.append(("accelerometer", dict(seed=seed, law=law, n_modes=modes, n_samples=n_samples, measured="a")))
        seed += 1
    for i in range(n):
        out.append(("noise_3_5", dict(seed=seed, law=SINGLE[(i + 3) % len(SINGLE)], n_modes=modes,
                                      n_samples=n_samples, noise=0.03 + 0.02 * (i % 3) / 2)))
        seed += 1
    for i in range(n):
        out.append(("hysteresis", dict(seed=seed, hysteretic=True, n_modes=modes or 2, n_samples=n_samples)))
        seed += 1
    for i in range(n):
        out.append(("out_of_vocabulary", dict(seed=seed, hysteretic=True, n_modes=modes or 2, n_samples=n_samples)))
        seed += 1
    for i in range(n):
        out.append(("control", dict(seed=seed, law="none", n_modes=modes, n_samples=n_samples,
                                    measured="a" if i % 2 else "y")))
        seed += 1
    # round by round (the i-th case of every category, then the next), so a run cut short covers every
    # category; a displacement case and its accelerometer twin (same seed) stay together
    rank, seen = [], {}
    for cat, kw in out:
        key = "displacement" if cat == "accelerometer" else cat
        if cat != "accelerometer":
            seen[key] = seen.get(key, -1) + 1
        rank.append(seen[key])
    order = sorted(range(len(out)), key=lambda j: (rank[j], j))
    return [out[j] for j in order]


def campaign(args):
    n = args.cases or (1 if args.quick else 3)
    args.cases = n
    rows = []
    t_all = time.perf_counter()
    plan = _campaign_cases(n, args.quick, args.samples)
    path = Path(args.out) if args.out else Path(__file__).parent / "results" / (
        "concealed_campaign_quick.json" if args.quick else "concealed_campaign.json")
    for i, (cat, kw) in enumerate(plan, 1):
        kw = dict(kw)
        laws = LAWS
        if kw.pop("hysteretic", False):
            case = identification._diagnosis_synthetic.hysteretic_case(kw.pop("seed"), **kw)
            expected = [("bouc_wen", case["dof"])] if cat == "hysteresis" else []
            if cat == "out_of_vocabulary":
                laws = LAWS_WITHOUT_HYSTERESIS
        else:
            case = identification.concealed_case(kw.pop("seed"), kw.pop("law"), **kw)
            expected = [] if case["law"] == "none" else [(case["law"], case["dof"])]
            if case.get("second"):
                expected.append((case["second"], case["second_dof"]))
        diag, err, secs = diagnose_case(case, laws)
        row = {"category": cat, "law": case["law"], "second": case.get("second"), "dof": case["dof"],
               "second_dof": case.get("second_dof"), "noise": case["noise"], "n_modes": case["n_modes"],
               "measured": case.get("measured", "y"), "expected": expected, "seconds": secs, "error": err}
        if diag is not None:
            found = [(c.name, c.dof) for c in diag.missing_physics]
            row.update(found=found, explained=diag.explained, residual_over_noise=diag.residual_over_noise,
                       nrmse_before=diag.baseline_fit.nrmse_validation, nrmse_after=diag.augmented_fit.nrmse_validation,
                       noise_floor=diag.noise_floor,
                       all_named=bool(expected) and {e[0] for e in expected} <= {f[0] for f in found},
                       all_named_at_dof=bool(expected) and set(map(tuple, expected)) <= set(found))
        rows.append(row)
        print(f"[{i:2d}/{len(plan)}] {cat:<18s} truth {expected or case['law']} -> "
              f"{row.get('found')} explained {row.get('explained')} residual/noise "
              f"{row.get('residual_over_noise', float('nan')):.3g} ({secs:.1f} s)", flush=True)
        _write_campaign(path, args, rows, len(plan), time.perf_counter() - t_all, final=False)
    summary = _write_campaign(path, args, rows, len(plan), time.perf_counter() - t_all, final=True)
    for k, v in summary.items():
        print(f"{k:<34s} {v}")
    print(f"wrote {path}")
    return 0


def _write_campaign(path, args, rows, n_planned, total, final):
    def share(cat, key):
        rs = [r for r in rows if r["category"] == cat and r["error"] is None]
        return (sum(bool(r.get(key)) for r in rs) / len(rs)) if rs else None

    oov = [r for r in rows if r["category"] == "out_of_vocabulary" and r["error"] is None]
    ctrl = [r for r in rows if r["category"] == "control" and r["error"] is None]
    summary = {
        "two_effect_both_named_share": share("two_effect", "all_named"),
        "two_effect_both_named_at_dof_share": share("two_effect", "all_named_at_dof"),
        "two_effect_explained_share": share("two_effect", "explained"),
        "target_two_effect_both_named": 0.9,
        "displacement_top1_share": share("displacement", "all_named"),
        "accelerometer_top1_share": share("accelerometer", "all_named"),
        "noise_3_5_top1_share": share("noise_3_5", "all_named"),
        "hysteresis_named_share": share("hysteresis", "all_named"),
        "out_of_vocabulary_flagged_share": (sum(r["explained"] is False for r in oov) / len(oov)) if oov else None,
        "target_out_of_vocabulary_flagged": 0.9,
        "false_alarms": sum(bool(r.get("found")) for r in ctrl),
        "n_controls": len(ctrl),
        "errors": sum(r["error"] is not None for r in rows),
        "median_seconds": float(np.median([r["seconds"] for r in rows])) if rows else None,
        "n_cases_per_category": {c: sum(r["category"] == c for r in rows) for c in dict.fromkeys(
            r["category"] for r in rows)},
    }
    out = {"benchmark": "concealed-campaign", "data": "synthetic stand-in recordings (issue 20 categories)",
           "quick": bool(args.quick), "complete": bool(final), "cases_planned": n_planned,
           "settings": {"cases_per_category": args.cases, "samples": args.samples}, "summary": summary,
           "cases": rows, "seconds_total": total, "load_average": os.getloadavg(),
           "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(),
                       "python": platform.python_version()}}
    atomic_write_text(path, json.dumps(out, indent=1, default=float) + "\n", overwrite=True)
    return summary


def _write(args, rows, n_cases, total, final):
    """Summary of the cases so far -> JSON (rewritten after every case, so a cut-off run still reports)."""
    names = list(LAWS) + ["none"]
    confusion = {t: {p: 0 for p in names + ["error"]} for t in names}
    for r in rows:
        confusion[r["law"]][r["named"] if r["named"] in names else "error"] += 1
    effect = [r for r in rows if r["law"] != "none"]
    controls = [r for r in rows if r["law"] == "none"]
    right = [r for r in effect if r["named"] == r["law"]]
    dof_cases = [r for r in right if r["n_modes"] >= 2]
    halved = [r for r in effect if r["nrmse_after"] is not None and r["nrmse_after"] <= 0.5 * r["nrmse_before"]]
    # where the baseline misfit is under twice the noise floor, halving it is impossible: count those apart
    noise_limited = [r for r in effect if r not in halved and r["nrmse_after"] is not None
                     and r.get("noise_floor") and r["nrmse_before"] < 2 * r["noise_floor"]
                     and r["nrmse_after"] <= 1.25 * r["noise_floor"]]
    peer_right = [r for r in effect if r["peer_named"] == r["law"]]
    # parameter errors where the DOF is right too (a single mode cannot tell which DOF carries a rank-one
    # mass or stiffness: only m phi_d^2 is identified, so a right law at another DOF has other numbers)
    par_err = [e for r in right if r["named_dof"] == r["dof"] for e in r.get("parameter_rel_error", {}).values()]
    ours_time = float(np.mean([r["seconds"] for r in rows]))
    peer_time = float(np.mean([r["peer_seconds"] for r in rows]))
    before = [r["nrmse_before"] for r in effect if r["nrmse_before"] is not None]
    after = [r["nrmse_after"] for r in effect if r["nrmse_after"] is not None]
    summary = {
        "n_cases": len(rows),
        "n_effect_cases": len(effect),
        "top1_share": len(right) / max(1, len(effect)),
        "target_top1_share": 0.9,
        "located_dof_share": (sum(r["named_dof"] == r["dof"] for r in dof_cases) / len(dof_cases))
        if dof_cases
        else None,
        "located_dof_share_1_mode": (
            sum(r["named_dof"] == r["dof"] for r in right if r["n_modes"] == 1)
            / max(1, sum(r["n_modes"] == 1 for r in right))
        ),
        "halved_share": len(halved) / max(1, len(effect)),
        "halved_or_noise_limited_share": (len(halved) + len(noise_limited)) / max(1, len(effect)),
        "false_alarms": sum(r["named"] != "none" for r in controls),
        "n_controls": len(controls),
        "errors": sum(r["error"] is not None for r in rows),
        "median_parameter_rel_error": float(np.median(par_err)) if par_err else None,
        "max_parameter_rel_error": float(np.max(par_err)) if par_err else None,
        "peer_sindy_top1_share": len(peer_right) / max(1, len(effect)),
        "median_nrmse_before": float(np.median(before)) if before else None,
        "median_nrmse_after": float(np.median(after)) if after else None,
        "modes_covered": sorted({int(r["n_modes"]) for r in rows}),
        "noise_range": [float(min(r["noise"] for r in rows)), float(max(r["noise"] for r in rows))],
    }
    out = {
        "benchmark": "concealed",
        "data": "synthetic stand-in recordings (random modal structures with one concealed effect)",
        "quick": bool(args.quick),
        "complete": bool(final),
        "cases_planned": n_cases,
        "settings": {"cases_per_law": args.cases_per_law, "controls": args.controls, "samples": args.samples,
                     "spread_dofs": bool(getattr(args, "spread_dofs", False))},
        "ratios": {"sindy_equation_error": peer_time / ours_time},
        "summary": summary,
        "confusion": confusion,
        "cases": rows,
        "seconds_total": total,
        "load_average": os.getloadavg(),
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(), "python": platform.python_version()},
    }
    path = (
        Path(args.out)
        if args.out
        else Path(__file__).parent / "results" / ("concealed_quick.json" if args.quick else "concealed.json")
    )
    atomic_write_text(path, json.dumps(out, indent=1, default=float) + "\n", overwrite=True)
    return summary, confusion, path


if __name__ == "__main__":
    raise SystemExit(main())
