"""Benchmark: modal identification, ours (pLSCF + LSFD) vs sdypy-EMA (LSCF + LSFD), same FRFs.

Synthetic (stand-in) truth: modal superposition with the landing gear's Table 1
frequencies below 500 Hz (seed 000; close pairs 78.52/84.00 and 433.49/435.64
Hz), zeta 1-2 %, random real mass-normalised shapes at 10 outputs, two
driving-point references, 1 % proportional complex noise, df 0.25 Hz, band
5-500 Hz (two modes above the band).  sdypy-EMA handles one reference: it gets
reference 1 and, generously, the TRUE frequencies as its pole-picking hints
(``select_closest_poles``; its interactive picker needs a GUI).  Ours runs
fully automatic, with both references and with reference 1 only.

Run: ``python benchmarks/modal_id.py [--quick]`` -> table + benchmarks/results/modal_id.json
(``--quick``: best of 2 timing repeats instead of 3, the same FRFs; results/modal_id_quick.json with the
full run's ratio beside it).
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))  # the shared synthetic truth
sys.path.insert(0, str(HERE))  # _common

import _modal_id_truth as T  # noqa: E402

import identification as ident  # noqa: E402
import rom  # noqa: E402
from rom._files import atomic_write_text  # noqa: E402

rom.configure()  # float64, one CPU device per core

REPEATS = 3
SDYPY_ORDER = int(os.environ.get("SDYPY_ORDER", 50))
FMIN, FMAX = 5.0, 500.0


def _scores(t, f, z, phi):
    """Per true mode: frequency error %, damping error %, MAC, matched by nearest frequency (None if absent)."""
    f_true, z_true, phi_true = t["freq_hz"][:10], t["zeta"][:10], t["phi"][:, :10]
    f = np.asarray(f, float)
    rows, used = [], []
    for j in range(10):
        k = int(np.argmin(np.abs(f - f_true[j]))) if f.size else None
        if k is None or abs(f[k] / f_true[j] - 1) > 0.01 or k in used:
            rows.append({"f_true": float(f_true[j]), "found": False})
            continue
        used.append(k)
        m = float(ident.mac(np.real_if_close(phi[:, k]), phi_true[:, j])[0, 0])
        rows.append({"f_true": float(f_true[j]), "found": True, "f": float(f[k]),
                     "f_err_pct": float(100 * (f[k] / f_true[j] - 1)),
                     "zeta_err_pct": float(100 * (z[k] / z_true[j] - 1)), "mac": m})
    return rows


def run_ours(frf):
    res = ident.identify_modal(frf, FMIN, FMAX)
    return res.frequencies_hz, res.damping, res.real_shapes


def run_sdypy(frf, hints):
    import sdypy.EMA as EMA

    h = frf.frf[:, 0, :]  # single reference (driving point = output 0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = EMA.Model(frf=h, freq=frf.freq, lower=FMIN, upper=FMAX, pol_order_high=SDYPY_ORDER,
                      frf_form=frf.kind, driving_point=0)
        m.get_poles("lscf", show_progress=False)
        m.select_closest_poles(list(hints))
        m.get_constants(whose_poles="own", f_lower=FMIN, f_upper=FMAX)
        phi = np.real(m.normal_mode()) if hasattr(m, "normal_mode") else np.real(m.phi)
    return np.asarray(m.nat_freq), np.asarray(m.nat_xi), phi


def timed(fn, *a, repeats=REPEATS):
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn(*a)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="best of 2 timing repeats (the full run: 3), the same FRFs")
    args = ap.parse_args(argv)
    repeats = 2 if args.quick else REPEATS
    t = T.truth(seed=1)
    frf = T.frf(t, df=0.25, noise=0.01, seed=2)
    one_ref = rom.FRFData(frf.freq, frf.frf[:, :1], frf.outputs, frf.inputs[:1], frf.kind)
    t_ours, ours = timed(run_ours, frf, repeats=repeats)
    t_ours1, ours1 = timed(run_ours, one_ref, repeats=repeats)
    t_sd, sd = timed(run_sdypy, frf, t["freq_hz"][:10], repeats=repeats)
    results = {
        "ours_2ref": _scores(t, *ours),
        "ours_1ref": _scores(t, *ours1),
        "sdypy_ema_1ref_true_hints": _scores(t, *sd),
    }

    def n_found(rows):
        return sum(r["found"] for r in rows)

    def pair_resolved(f, lo, hi):
        f = np.asarray(f)
        return len(set(np.round(f[(f > lo) & (f < hi)], 6).tolist())) == 2  # two distinct poles, not one twice

    print(f"{'mode':>4} {'f_true':>8} | {'ours 2-ref: df%':>15} {'dz%':>7} {'MAC':>7} | "
          f"{'ours 1-ref: df%':>15} {'dz%':>7} {'MAC':>7} | {'sdypy 1-ref: df%':>16} {'dz%':>7} {'MAC':>7}")

    def cell(r):
        return (f"{r['f_err_pct']:15.4f} {r['zeta_err_pct']:7.2f} {r['mac']:7.4f}" if r["found"]
                else f"{'missing':>15} {'':7} {'':7}")

    for j in range(10):
        print(f"{j + 1:4d} {t['freq_hz'][j]:8.2f} | {cell(results['ours_2ref'][j])} | "
              f"{cell(results['ours_1ref'][j])} | {cell(results['sdypy_ema_1ref_true_hints'][j])}")
    print(f"time: ours 2-ref {t_ours:.3f} s, ours 1-ref {t_ours1:.3f} s, sdypy-EMA {t_sd:.3f} s "
          f"(ratio sdypy/ours {t_sd / t_ours:.2f})")
    import sdypy.EMA as EMA

    out = {
        "benchmark": "modal_id",
        "description": __doc__.strip().splitlines()[0],
        "data": "SYNTHETIC stand-in FRFs (modal superposition, landing-gear Table 1 frequencies), 1 % noise",
        "ratios": {"sdypy_ema": t_sd / t_ours},
        "times_s": {
            "ours_2ref": t_ours,
            "ours_1ref": t_ours1,
            "sdypy_ema": t_sd,
            "repeats": repeats,
            "statistic": "min",
        },
        "modes_found": {k: n_found(v) for k, v in results.items()},
        "close_pairs_resolved": {
            name: {"78.5/84.0": pair_resolved(f, 76, 86), "433.5/435.6": pair_resolved(f, 432, 437)}
            for name, f in (("ours_2ref", ours[0]), ("ours_1ref", ours1[0]), ("sdypy_ema_1ref_true_hints", sd[0]))
        },
        "per_mode": results,
        "settings": {
            "ours": "identify_modal defaults (orders 1..40, automatic clustering selection)",
            "sdypy_ema": "Model(pol_order_high=SDYPY_ORDER, frf_form=receptance, driving_point=0), lscf, "
            "select_closest_poles(true frequencies), get_constants(lsfd), normal_mode()",
            "band_hz": [FMIN, FMAX],
            "df_hz": 0.25,
        },
        "versions": {"sdypy_ema": getattr(EMA, "__version__", "?"), "numpy": np.__version__},
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(), "python": platform.python_version()},
    }
    if args.quick:
        from _common import quick_vs_full

        out["quick"] = True
        out["relation_to_full_run"] = quick_vs_full(
            "modal_id", out["ratios"], "best of 2 timing repeats (full: best of 3) on the same FRFs; the "
            "machine's load at the time moves the ratio more than the repeat count")
    path = HERE / "results" / ("modal_id_quick.json" if args.quick else "modal_id.json")
    atomic_write_text(path, json.dumps(out, indent=1) + "\n", overwrite=True)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
