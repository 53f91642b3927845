"""Example models and data shipped with the package, each stating how it was made.

* ``gear``: ``landing_gear_rom.json``, the landing-gear ROM the drop stage of ``python -m rom reproduce``
  flies (modal-rom/1);
* ``wing``: ``wing_rom.json``, the wing ROM its flight and gust stages fly;
* ``static_test``: ``landing_gear_table2_static_test.csv``, seed 000 Table 2 (PUBLISHED TABLE) as a
  static-test CSV, compression reading;
* ``frf``: ``landing_gear_modal_test.uff``, FRFs of a virtual modal test of the gear article (SYNTHETIC
  STAND-IN), UFF 58, a few outputs x 1 reference;
* ``drop``: ``landing_gear_drop_A_recording.csv``, a virtual drop (case A) of the ``gear`` ROM (SYNTHETIC),
  recording CSV with the accelerometer channel ``a:mass:z`` on the equivalent mass;
* ``sweep_spec``: ``sweep_drop_A.json``, a 64-case sweep SPEC of case A with the ``gear`` ROM;
* ``diagnosis_model``, ``diagnosis_train``, ``diagnosis_validation``: ``diagnosis_model.json``,
  ``diagnosis_train_recording.csv``, ``diagnosis_validation_recording.csv``, the reproduce job's diagnosis
  case (SYNTHETIC STAND-IN 2-mode structure with a concealed cubic stiffness) for ``python -m rom diagnose``.

The two ROMs are *identified*, not measured: their linear part comes from the
virtual modal test of a synthetic stand-in FE article (the papers publish no
mode shapes) and their nonlinear stiffness from the papers' published static
tables (seed 000 Table 2, seed 001 Table 3).  Every file carries its provenance
(``meta["provenance"]`` of a model, the ``#`` comment lines of a CSV, the id
lines of the UFF datasets); :func:`provenance` returns it as text and
``index.json`` beside the files lists all of them.

The files are regenerated from the library by ``python -m rom examples --out
DIR`` (``rom/cli/examples.py``); ``tests/test_examples.py`` checks that the
shipped files load with the documented readers and (slow suite) that a fresh
regeneration gives the same numbers.

Readers::

    import rom, identification
    gear = rom.examples.load_model("gear")                          # rom.load_model
    drop = rom.examples.read_recording("drop")                      # rom.read_recording
    test = identification.read_static_test(rom.examples.path("static_test"))
    frf = identification.read_uff_frf(rom.examples.path("frf"))
"""

from __future__ import annotations

import json
from pathlib import Path

FILES = {
    "gear": "landing_gear_rom.json",
    "wing": "wing_rom.json",
    "static_test": "landing_gear_table2_static_test.csv",
    "frf": "landing_gear_modal_test.uff",
    "drop": "landing_gear_drop_A_recording.csv",
    "sweep_spec": "sweep_drop_A.json",
    "diagnosis_model": "diagnosis_model.json",
    "diagnosis_train": "diagnosis_train_recording.csv",
    "diagnosis_validation": "diagnosis_validation_recording.csv",
}
"""Example name -> file name in this folder."""

MODELS = ("gear", "wing", "diagnosis_model")
"""The examples that are modal-rom/1 models."""
RECORDINGS = ("drop", "diagnosis_train", "diagnosis_validation")
"""The examples that are recording CSVs."""

INDEX = "index.json"
"""The folder's index: per example its file, kind, reader and provenance (written with the files)."""

_HERE = Path(__file__).resolve().parent


def path(name: str) -> Path:
    """The installed path of example ``name`` (one of :data:`FILES`).

    Args:
        name: a key of :data:`FILES` (``"gear"``, ``"wing"``, ``"static_test"``, ``"frf"``, ``"drop"``, ...).

    Returns:
        The file inside the installed ``rom/examples`` folder.
    """
    if name not in FILES:
        raise ValueError(f"unknown example {name!r}; the shipped examples are {sorted(FILES)}")
    p = _HERE / FILES[name]
    if not p.is_file():
        raise FileNotFoundError(f"example {name!r}: {p} is missing from the installation "
                                "(regenerate with: python -m rom examples --out DIR)")
    return p


def load_model(name: str = "gear"):
    """The shipped ROM ``name`` (``"gear"``, ``"wing"`` or ``"diagnosis_model"``) as a ``rom.ModalROM``.

    Args:
        name: ``"gear"`` (the landing-gear ROM the drop stage flies, with its modal participation),
            ``"wing"`` (the wing ROM the flight and gust stages fly) or ``"diagnosis_model"`` (the linear
            synthetic stand-in of the diagnosis example).

    Returns:
        The model, read with :func:`rom.load_model`; ``meta["provenance"]`` says how it was made.
    """
    from .._io import load_model as _load

    if name not in MODELS:
        raise ValueError(f"load_model reads the shipped ROMs {MODELS}, got {name!r}")
    return _load(path(name))


def read_recording(name: str = "drop"):
    """The shipped recording ``name`` (one of :data:`RECORDINGS`) as a ``rom.Recording`` (:func:`rom.read_recording`)."""
    from .._io import read_recording as _read

    if name not in RECORDINGS:
        raise ValueError(f"read_recording reads the shipped recordings {RECORDINGS}, got {name!r}")
    return _read(path(name))


def index() -> dict:
    """The folder's ``index.json``: {name: {"file", "kind", "reader", "provenance", ...}}."""
    return json.loads((_HERE / INDEX).read_text(encoding="utf-8"))["examples"]


def provenance(name: str) -> str:
    """How example ``name`` was produced (the text also stored in the file itself)."""
    path(name)
    return index()[name]["provenance"]


__all__ = ["FILES", "MODELS", "RECORDINGS", "index", "load_model", "path", "provenance", "read_recording"]
