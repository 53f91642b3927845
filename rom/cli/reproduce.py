"""``python -m rom reproduce``: both papers end to end on the embedded data."""

from __future__ import annotations

import importlib
import json
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from . import _profile

HELP = "reproduce both papers from the embedded seed tables and virtual test articles; writes summary.json"
EPILOG = """\
example (the CI-sized run; the full run drops --quick):
  python -m rom reproduce --quick --out out/reproduce_quick"""

# Order matters: later stages use artefacts of earlier ones.
STAGES = [
    "foundation",
    "articles",
    "modal_identification",
    "static_identification",
    "drop",
    "flight",
    "gust",
    "uncertainty",
    "diagnosis",
]


@dataclass
class Context:
    out: Path
    quick: bool
    artifacts: dict = field(default_factory=dict)
    report: list = field(default_factory=list)

    def log(self, msg: str) -> None:
        print(f"  {msg}", flush=True)


def add_arguments(p):
    p.add_argument("--out", required=True,
                   help="output folder: new or empty; a folder with files needs --overwrite, which replaces only the "
                        "files this run writes (listed in run_manifest.json)")
    p.add_argument("--quick", action="store_true",
                   help="CI-sized run: fewer optimiser steps and posterior samples, shorter drops and flight legs, "
                        "no recovery or reduction-consistency checks; still minutes on a 2-core machine, mostly "
                        "XLA compilation (summary.json's stages.<name>.seconds says where the time went)")
    p.add_argument("--only", nargs="+", default=None, metavar="STAGE", choices=STAGES,
                   help=f"run only these stages (and nothing that needs skipped ones): {', '.join(STAGES)}")
    p.add_argument("--overwrite", action="store_true", help="write into a folder that has files, replacing ours")
    p.add_argument("--profile", action="store_true",
                   help="print compile and run time per stage (summary.json key 'profile'; see rom/cli/_profile.py)")


def _merge(dst: dict, src: dict) -> None:
    for k, v in src.items():
        if isinstance(v, dict) and isinstance(dst.get(k), dict):
            _merge(dst[k], v)
        else:
            dst[k] = v


def run(args) -> int:
    import rom
    import rom._files
    from rom._files import OutputSet

    out = Path(args.out)
    if args.only is not None:
        unknown = [n for n in args.only if n not in STAGES]
        if unknown or not args.only:
            raise ValueError(f"--only names unknown stage(s) {unknown}; stages are {STAGES}")
    # Fail fast: the stages write dozens of files with fixed names; a user's file among them must not be lost.
    resume_state = {"uncertainty_chunks"}  # the sweep's chunks: resumed, not outputs
    present = sorted(p.name for p in out.iterdir() if p.name not in resume_state) if out.is_dir() else []
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out} is a file, expected a folder")
    if present and not args.overwrite:
        raise FileExistsError(
            f"--out {out} is not empty ({', '.join(present[:5])}{' ...' if len(present) > 5 else ''}); "
            "use a new folder or pass --overwrite (replaces only the files this run writes)"
        )
    outs = OutputSet([out], overwrite=args.overwrite, manifest=out / "run_manifest.json", command="reproduce",
                     exclude=[out / n for n in resume_state])
    outs.plan(out / "summary.json", out / "report.md")
    ctx = Context(out=out, quick=args.quick)
    summary: dict = {"format": "reproduce-summary/1", "quick": bool(args.quick), "stages": {}}
    ctx.report.append("# Reproduction report\n")
    ctx.report.append(
        "Synthetic stand-ins (virtual test articles, aero tables, drop and flight recordings) are "
        "labelled as such; published numbers come from the seed papers' tables.\n"
    )
    failed = []
    profile = _profile.CompileProfile().start() if getattr(args, "profile", False) else None
    t_all = time.perf_counter()
    with outs:  # every file of the run is written at the end, with the manifest (all or none)
        for i, name in enumerate(STAGES, 1):
            if args.only is not None and name not in args.only:
                continue
            mod = importlib.import_module(f"rom.cli.stages.{name}")
            print(f"[{i}/{len(STAGES)}] {mod.TITLE}", flush=True)
            mark = profile.mark() if profile else None
            t0 = time.perf_counter()
            try:
                keys = mod.run(ctx) or {}
                _merge(summary, keys)
                status = "ok"
            except Exception as exc:  # a failing stage is reported, the others still run
                if getattr(args, "debug", False):
                    traceback.print_exc()
                status = f"failed: {type(exc).__name__}: {' '.join(str(exc).split())}"
                failed.append(name)
                ctx.report.append(f"\n## {mod.TITLE}\n\n**Stage failed**: {status}\n")
            summary["stages"][name] = {"status": status, "seconds": round(time.perf_counter() - t0, 2)}
            print(f"      {status} ({time.perf_counter() - t0:.1f} s)", flush=True)
            if profile:
                assert mark is not None  # taken when profiling
                summary.setdefault("profile", {})[name] = profile.since(mark, time.perf_counter() - t0)
        summary["total_seconds"] = round(time.perf_counter() - t_all, 2)
        if profile:
            profile.stop()
            _profile.print_profile(summary.get("profile", {}))
        rom._files.atomic_write_text(
            out / "summary.json", json.dumps(summary, indent=2) + "\n", overwrite=args.overwrite
        )
        rom._files.atomic_write_text(out / "report.md", "\n".join(ctx.report) + "\n", overwrite=args.overwrite)
    replaced = [p for p in outs.existing()]
    print(f"wrote {len(outs.written)} files to {out} (listed in run_manifest.json) in {summary['total_seconds']} s"
          + (f"; replaced {len(replaced)} existing file(s)" if replaced else ""))
    return 1 if failed else 0
