"""Executing the research notebooks (notebooks/*.ipynb): one place for the tests and for saving outputs.

A notebook runs with nbclient (kernel ``python3``) in a temporary working directory, so it cannot
write into the repository, with the repository first on ``PYTHONPATH`` (the kernel imports this
checkout's packages even when they are not installed) and the inline matplotlib backend.  Every
notebook ends with a cell whose last expression is ``summary`` (a dict of plain numbers and
strings); :func:`fresh_summary` reads it back from the kernel as JSON, and a saved notebook stores that
JSON beside the displayed text (``application/json`` of the last cell's result), which
:func:`saved_summary` reads: nothing in a notebook file is ever evaluated.

Run as a script to execute notebooks and save their outputs in place::

    PYTHONPATH=$PWD python tests/_notebooks.py notebooks/02_composite_wing.ipynb [...]
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO / "notebooks"
PROBE = "import json as _json\nprint(_json.dumps(summary))"
CACHES = {".jax-cache", ".pytest_cache", ".ruff_cache"}  # the test run's own (git-ignored) caches


def _run(nb, workdir):
    """Execute ``nb`` in place; the kernel's environment (not this process's) gets the path and backend."""
    import nbclient

    env = dict(os.environ, MPLBACKEND="module://matplotlib_inline.backend_inline",
               PYTHONPATH=os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p))
    client = nbclient.NotebookClient(nb, timeout=1200, kernel_name="python3", record_timing=False,
                                     resources={"metadata": {"path": str(workdir)}})
    client.execute(env=env)


def _run_with_summary(nb, workdir):
    """Execute ``nb`` in place with a probe cell that prints ``summary`` as JSON; returns the summary."""
    import nbformat

    nb.cells.append(nbformat.v4.new_code_cell(PROBE))
    _run(nb, workdir)
    text = "".join(o.get("text", "") for o in nb.cells[-1].outputs if o.get("name") == "stdout")
    nb.cells.pop()
    return json.loads(text.strip().splitlines()[-1])


def fresh_summary(name, workdir):
    """(fresh ``summary`` dict, number of PNG outputs) of notebook ``name`` re-executed in ``workdir``.

    The saved file is not changed; a probe cell appended to the in-memory copy prints the summary as JSON.
    """
    import nbformat

    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    before = {p.name for p in REPO.iterdir()} | CACHES
    summary = _run_with_summary(nb, workdir)
    new = {p.name for p in REPO.iterdir()} - before
    assert not new, f"{name} wrote {sorted(new)} into the repository"
    return summary, png_count(nb)


def png_count(nb) -> int:
    return sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code"
               for o in c.get("outputs", []))


def _summary_result(nb, name):
    last = [c for c in nb.cells if c.cell_type == "code"][-1]
    shown = [o for o in last.get("outputs", []) if o.get("output_type") == "execute_result"]
    if not shown:
        raise AssertionError(f"{name}: the last code cell shows no summary (execute_result)")
    return shown[-1]


def saved_summary(name) -> dict:
    """The ``summary`` dict of the saved notebook ``name``: the JSON stored with its last cell's result."""
    import nbformat

    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    data = _summary_result(nb, name)["data"]
    if "application/json" not in data:
        raise AssertionError(f"{name}: the summary is saved without its JSON (re-save with tests/_notebooks.py)")
    return data["application/json"]


def compare(fresh, saved, rtol, path="summary"):
    """Differences between two summaries: numbers to ``rtol`` (relative, absolute below 1e-12), others equal."""
    out = []
    if isinstance(saved, dict):
        if not isinstance(fresh, dict) or set(fresh) != set(saved):
            return [f"{path}: keys {sorted(fresh) if isinstance(fresh, dict) else fresh} != {sorted(saved)}"]
        for k in saved:
            out += compare(fresh[k], saved[k], rtol, f"{path}[{k!r}]")
    elif isinstance(saved, (list, tuple)):
        if len(fresh) != len(saved):
            return [f"{path}: length {len(fresh)} != {len(saved)}"]
        for k, (a, b) in enumerate(zip(fresh, saved)):
            out += compare(a, b, rtol, f"{path}[{k}]")
    elif isinstance(saved, bool) or saved is None or isinstance(saved, str):
        if fresh != saved:
            out.append(f"{path}: {fresh!r} != saved {saved!r}")
    elif isinstance(saved, (int, float)):
        if not math.isclose(float(fresh), float(saved), rel_tol=rtol, abs_tol=1e-12):
            out.append(f"{path}: {fresh!r} != saved {saved!r} (rtol {rtol:g})")
    elif fresh != saved:
        out.append(f"{path}: {fresh!r} != saved {saved!r}")
    return out


if __name__ == "__main__":
    import nbformat

    for arg in sys.argv[1:]:
        nb = nbformat.read(arg, as_version=4)
        with tempfile.TemporaryDirectory(prefix="nb_") as tmp:
            summary = _run_with_summary(nb, tmp)
        _summary_result(nb, arg)["data"]["application/json"] = summary
        nbformat.write(nb, arg)
        print(f"{arg}: executed and saved, {png_count(nb)} figures, {Path(arg).stat().st_size / 1e3:.0f} kB")
