"""``python -m rom <command>``: the command-line hub.

Each command is a module ``rom.cli.<name>`` with ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int`` (optionally ``DESCRIPTION``
and ``EPILOG`` for its ``--help``).  The CLI sits on top of all three packages,
so its modules may import ``identification`` freely.

Exit codes (:data:`EXIT_CODES`) are the same for every command; errors are one
line on stderr, the traceback only with ``--debug``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import traceback
import warnings

from integrators import configure

COMMANDS = ["simulate", "modal", "static", "drop", "flight", "gust", "flutter", "diagnose", "sweep", "reproduce", "examples"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_CODES = {
    EXIT_OK: "success: every output written",
    EXIT_FAILED: "the run failed (a solver failure, failed sweep cases beyond --allow-failed, a failed stage, "
                 "an I/O error); a result that is one (simulate up to the failure, the sweep summary) is written",
    EXIT_USAGE: "bad input or usage (unreadable or malformed file, bad option, an output that exists without "
                "--overwrite); nothing written",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C); no outputs of the run written (a sweep keeps its finished chunks "
                      "and resumes)",
}
EPILOG = "exit codes:\n" + "\n".join(f"  {k:<4d} {v}" for k, v in EXIT_CODES.items()) + (
    "\n\nErrors are printed as one line on stderr; --debug (before or after the command) adds the traceback.\n"
    "No command replaces a file it did not write in the same run unless given --overwrite; each checks all its\n"
    "outputs before computing and writes them all together (with a run_manifest.json or <out>.manifest.json\n"
    "listing them) or none.")

# Bad input or usage (exit 2).  Other OSErrors (disk full, I/O) and everything else are run failures (exit 1).
USAGE_ERRORS = (ValueError, TypeError, KeyError, IndexError, FileExistsError, FileNotFoundError, IsADirectoryError,
                NotADirectoryError, PermissionError)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m rom",
        description="Differentiable nonlinear modal ROMs of flexible aerospace structures.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--debug", action="store_true", help="print the traceback of an error")
    parser.add_argument("--no-cache", action="store_true",
                        help="compile everything afresh: do not read or write the compiled-program cache "
                             "(default: kept in $ROM_CACHE_DIR or ~/.cache/modal-rom/xla; ROM_NO_CACHE=1 does the same)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        mod = importlib.import_module(f"rom.cli.{name}")
        p = sub.add_parser(name, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                           epilog=getattr(mod, "EPILOG", None), formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.add_argument(
            "--debug", action="store_true", default=argparse.SUPPRESS, help="print the traceback of an error"
        )
        p.set_defaults(_run=mod.run)
    return parser


def one_line(exc: BaseException) -> str:
    """The exception as one line: its message (KeyError: the key named; OSError: file and reason)."""
    if isinstance(exc, KeyError) and len(exc.args) == 1:
        msg = f"missing key {exc.args[0]!r}"
    elif isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        msg = f"{exc.filename}: {exc.strerror}"
    else:
        msg = str(exc) or type(exc).__name__
    return " ".join(msg.split())


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {' '.join(str(message).split())}", file=sys.stderr if file is None else file)


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2, its message already printed)
        return int(exc.code or 0)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_USAGE
    debug = bool(getattr(args, "debug", False))
    # A second run of a command skips most of its compilation (the larger part of a short run's wait).
    configure(cpu_devices=None, compilation_cache=not args.no_cache)
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = _show_warning
        try:
            return int(args._run(args) or 0)
        except KeyboardInterrupt:
            if debug:
                traceback.print_exc()
            kept = "; its finished chunks are kept: run it again to resume" if args.command == "sweep" else ""
            print(f"interrupted: {args.command} stopped; no outputs of this run were written{kept}", file=sys.stderr)
            return EXIT_INTERRUPTED
        except json.JSONDecodeError as exc:
            _report(exc, debug, f"not valid JSON ({exc})")
            return EXIT_USAGE
        except USAGE_ERRORS as exc:
            _report(exc, debug)
            return EXIT_USAGE
        except OSError as exc:
            _report(exc, debug, prefix="I/O error: ")
            return EXIT_FAILED
        except Exception as exc:  # a failure of the run itself, not of its input
            _report(exc, debug, prefix=f"the run failed ({type(exc).__name__}): ")
            return EXIT_FAILED


def _report(exc, debug, msg=None, prefix=""):
    if debug:
        traceback.print_exc()
    hint = "" if debug else " (--debug for the traceback)" if prefix.startswith("the run") else ""
    print(f"error: {prefix}{msg or one_line(exc)}{hint}", file=sys.stderr)


def say_replaced(outs) -> None:
    old = outs.existing()
    if old:
        names = ", ".join(str(p.name) for p in old[:8]) + (f" and {len(old) - 8} more" if len(old) > 8 else "")
        print(f"--overwrite: replacing {len(old)} existing file(s): {names}")
