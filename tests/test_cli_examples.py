"""Every command's ``--help`` ends with a copy-paste example that runs as is (from the repository root).

The examples use only files a clean clone has (``rom/examples``) and write under ``out/``; here ``out/`` is
replaced by a fresh temporary folder and the line is otherwise run unchanged.  The cheap ones run in the
default suite, the expensive ones (reproduce, the full examples regeneration, flight, diagnosis, ...) in the
slow suite.
"""

import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

import rom
from rom.cli import COMMANDS, build_parser, main

ROOT = Path(__file__).resolve().parents[1]
CHEAP = ("simulate", "modal", "static")
"""Examples run in the default suite (measured on the shared 2-core machine under load 8-15: 29-39 s each with the
subprocess's jax import and compilation; drop 72 s and flutter 41 s there, so they run in the slow suite, and the
short in-process drop below covers ``drop`` without ``--model`` by default)."""
EXPENSIVE = tuple(c for c in COMMANDS if c not in CHEAP)


def _helps() -> dict:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return {name: p.format_help() for name, p in sub.choices.items()}


def example_lines(command: str, text: str) -> list[str]:
    """The example lines of a help text: lines after an ``example...:`` heading that start with the command."""
    lines, in_example = [], False
    for line in text.splitlines():
        if line.lower().startswith("example"):
            in_example = True
            continue
        if in_example and line.strip().startswith(f"python -m rom {command}"):
            lines.append(line.strip())
    return lines


def test_every_command_help_ends_with_a_runnable_example():
    helps = _helps()
    assert sorted(helps) == sorted(COMMANDS)
    for command, text in helps.items():
        lines = example_lines(command, text)
        assert lines, f"`python -m rom {command} --help` has no example line"
        last = [ln for ln in text.splitlines() if ln.strip()][-1].strip()
        assert last == lines[-1], f"{command}: the help does not end with its example (ends with {last!r})"
        for token in shlex.split(lines[-1]):
            # inputs are shipped files of a clean clone; outputs go to a folder under out/
            if "/" in token and not token.startswith("out/"):
                assert (ROOT / token).is_file(), f"{command}: example input {token} is not in the checkout"
        assert any(t.startswith("out/") for t in shlex.split(lines[-1])), f"{command}: example writes no out/ path"


def _run_example(command: str, tmp_path: Path) -> subprocess.CompletedProcess:
    line = example_lines(command, _helps()[command])[-1]
    args = [str(tmp_path / t[len("out/"):]) if t.startswith("out/") else t for t in shlex.split(line)]
    assert args[:3] == ["python", "-m", "rom"]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, *args[1:]], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=3000)


def _check_outputs(command: str, tmp_path: Path, p: subprocess.CompletedProcess):
    assert p.returncode == 0, f"{command}: exit {p.returncode}\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}"
    written = [f for f in tmp_path.rglob("*") if f.is_file()]
    assert written, f"{command}: the example wrote nothing"
    if command == "drop":
        data = json.loads((tmp_path / "drop_A" / "drop_results.json").read_text())
        assert data["model"].endswith("landing_gear_rom.json") and "shipped" in data["model_source"]
        a = data["cases"]["A"]
        # the tire carries at least the falling mass's weight; the energy books balance
        assert a["succeeded"] and a["peak_tire_force_n"] > float(rom.PAPER_DROP_CASES["A"].mass) * 9.80665
        assert a["energy_balance_error_pct"] < 1.0
    if command == "modal":
        model = rom.load_model(tmp_path / "modal_example" / "gear_linear.json")
        gear = rom.examples.load_model("gear")
        # consistency check between two of our models (both from the same stand-in article): the modes
        # identified from the shipped 4-output FRF file agree with the shipped ROM's first in-plane mode
        f = sorted(float(w) / (2 * 3.141592653589793) for w in model.omega)
        f_gear = float(min(gear.omega)) / (2 * 3.141592653589793)
        assert min(abs(x / f_gear - 1) for x in f) < 0.01


@pytest.mark.parametrize("command", CHEAP)
def test_cheap_examples_run_as_is(command, tmp_path):
    _check_outputs(command, tmp_path, _run_example(command, tmp_path))


@pytest.mark.slow
@pytest.mark.parametrize("command", EXPENSIVE)
def test_expensive_examples_run_as_is(command, tmp_path):
    _check_outputs(command, tmp_path, _run_example(command, tmp_path))


def test_drop_without_model_uses_the_shipped_gear_rom_and_says_so(tmp_path, capsys):
    """Short drop (20 ms at 1 ms steps) in-process: the model choice is printed and stored in the JSON."""
    out = tmp_path / "d"
    assert main(["drop", "--case", "A", "--out", str(out), "--duration", "0.02", "--dt", "1e-3",
                 "--no-figures"]) == 0
    said = capsys.readouterr().out
    shipped = rom.examples.path("gear")
    assert f"model: the shipped gear ROM {shipped}" in said
    data = json.loads((out / "drop_results.json").read_text())
    assert data["model"] == str(shipped) and data["model_source"].startswith("shipped example 'gear'")
    assert data["cases"]["A"]["succeeded"]
