"""``python -m rom reproduce``: both papers end to end on the embedded data."""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from rom._files import atomic_write_bytes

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

# Stages that read no other stage's artefacts.  In a whole run they go to a second process started first,
# so their time (mostly single-threaded tracing and compiling) overlaps the chain of the others on a machine
# with two or more cores; their files, summary keys and report section are merged where they stand in
# STAGES.  Same code and inputs in a fresh process: the same numbers as in one process.
SIDE_STAGES = ("diagnosis",)


@dataclass
class Context:
    out: Path
    quick: bool
    cache: bool = True  # pure, expensive results may come from the result cache (rom._result_cache)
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
    p.add_argument("--serial", action="store_true",
                   help=f"run every stage in this process, one after the other (by default {', '.join(SIDE_STAGES)} "
                        "runs in a second process beside the others)")
    p.add_argument("--profile", action="store_true",
                   help="print compile and run time per stage (summary.json key 'profile'; see rom/cli/_profile.py)")


def _merge(dst: dict, src: dict) -> None:
    for k, v in src.items():
        if isinstance(v, dict) and isinstance(dst.get(k), dict):
            _merge(dst[k], v)
        else:
            dst[k] = v


class _SideRun:
    """``python -m rom reproduce --only <stages>`` in a second process, into a folder of its own."""

    def __init__(self, names, args):
        self.names = tuple(names)
        self.folder = Path(tempfile.mkdtemp(prefix="rom-reproduce-side-"))
        self.out = self.folder / "out"
        cmd = [sys.executable, "-m", "rom"] + (["--no-cache"] if getattr(args, "no_cache", False) else [])
        cmd += ["reproduce", "--serial", "--only", *self.names, "--out", str(self.out)]
        cmd += (["--quick"] if args.quick else []) + (["--profile"] if getattr(args, "profile", False) else [])
        package_root = str(Path(__file__).resolve().parents[2])  # the same rom the parent runs
        env = {**os.environ, "PYTHONUNBUFFERED": "1",
               "PYTHONPATH": os.pathsep.join(p for p in (package_root, os.environ.get("PYTHONPATH")) if p)}
        self.log = open(self.folder / "log.txt", "w+")
        self.proc = subprocess.Popen(cmd, stdout=self.log, stderr=subprocess.STDOUT, env=env)
        self.merged = False
        self.child: dict = {}  # the side run's summary.json, once collected

    def __enter__(self) -> "_SideRun":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def collect(self, summary: dict, ctx) -> tuple[str, str]:
        """Wait; merge the side run's summary keys, report sections and files into this run.
        Returns (its console lines for the stages, a failure message or "")."""
        rc = self.proc.wait()
        self.log.seek(0)
        lines = self.log.read().splitlines()
        shown = [ln for ln in lines if not ln.startswith(("profile (", "wrote "))]
        shown = shown[:next((i for i, ln in enumerate(shown) if ln.startswith("stage ") and "total s" in ln),
                            len(shown))]
        try:
            child = json.loads((self.out / "summary.json").read_text())
        except (OSError, ValueError):
            tail = " | ".join(lines[-3:]) or "no output"
            return "\n".join(shown), f"the side process exited with code {rc} and wrote no summary: {tail}"
        if not self.merged:
            self.merged = True
            _merge(summary, {k: v for k, v in child.items()
                             if k not in ("format", "quick", "stages", "profile", "total_seconds")})
            report = (self.out / "report.md").read_text()
            cut = report.find("\n## ")
            if cut >= 0:
                ctx.report.append(report[cut:].rstrip("\n") + "\n")
            manifest = json.loads((self.out / "run_manifest.json").read_text())
            for entry in manifest["files"]:
                if entry["path"] not in ("summary.json", "report.md"):
                    data = (self.out / entry["path"]).read_bytes()
                    atomic_write_bytes(ctx.out / entry["path"], data, overwrite=True)
        self.child = child
        return "\n".join(shown).rstrip("\n"), ""

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.log.close()
        shutil.rmtree(self.folder, ignore_errors=True)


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
    ctx = Context(out=out, quick=args.quick, cache=not getattr(args, "no_cache", False))
    summary: dict = {"format": "reproduce-summary/1", "quick": bool(args.quick), "stages": {}}
    ctx.report.append("# Reproduction report\n")
    ctx.report.append(
        "Synthetic stand-ins (virtual test articles, aero tables, drop and flight recordings) are "
        "labelled as such; published numbers come from the seed papers' tables.\n"
    )
    failed = []
    profile = _profile.CompileProfile().start() if getattr(args, "profile", False) else None
    t_all = time.perf_counter()
    chosen = [n for n in STAGES if args.only is None or n in args.only]
    beside = [n for n in chosen if n in SIDE_STAGES]
    side = (_SideRun(beside, args) if beside and len(beside) < len(chosen) and not getattr(args, "serial", False)
            else None)
    # every file of the run is written at the end, with the manifest (all or none)
    with outs, (side if side is not None else contextlib.nullcontext()):
        for i, name in enumerate(STAGES, 1):
            if name not in chosen:
                continue
            if side is not None and name in side.names:
                t0 = time.perf_counter()
                shown, problem = side.collect(summary, ctx)
                print(shown, flush=True)
                waited = round(time.perf_counter() - t0, 2)
                if problem:
                    failed.append(name)
                    status = f"failed: {problem}"
                    ctx.report.append(f"\n## {name}\n\n**Stage failed**: {status}\n")
                    summary["stages"][name] = {"status": status, "seconds": waited, "process": "side"}
                    print(f"      {status}", flush=True)
                    continue
                summary["stages"][name] = {**side.child["stages"][name], "process": "side",
                                           "waited_seconds": waited}
                if side.child["stages"][name]["status"] != "ok":
                    failed.append(name)
                if profile and name in side.child.get("profile", {}):
                    summary.setdefault("profile", {})[name] = side.child["profile"][name]
                print(f"      (ran in a second process beside the stages before it; waited {waited:.1f} s for it "
                      "here)", flush=True)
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
            _profile.print_profile(summary.get("profile", {}), beside=side.names if side is not None else ())
        rom._files.atomic_write_text(
            out / "summary.json", json.dumps(summary, indent=2) + "\n", overwrite=args.overwrite
        )
        rom._files.atomic_write_text(out / "report.md", "\n".join(ctx.report) + "\n", overwrite=args.overwrite)
    replaced = [p for p in outs.existing()]
    print(f"wrote {len(outs.written)} files to {out} (listed in run_manifest.json) in {summary['total_seconds']} s"
          + (f"; replaced {len(replaced)} existing file(s)" if replaced else ""))
    return 1 if failed else 0
