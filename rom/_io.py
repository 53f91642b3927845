"""File formats: ``modal-rom/1`` (JSON) models and recording CSV files.

modal-rom/1::

    {"format": "modal-rom/1", "dofs": [...], "omega": [...] (rad/s), "zeta": [...],
     "phi": [[...] per dof], "quadratic": [[...] per mode] (optional),
     "cubic": [[...] per mode] (optional), "meta": {...} (optional)}

Unknown top-level keys are kept in ``meta["extra_fields"]`` on load so that later
minor additions (e.g. ``extra_forces``) never make an old reader fail.

Recording CSV: optional ``#`` comment lines, then a header.  Column ``t`` (s,
uniform), ``u:<dof>`` force (N), ``y:<dof>`` displacement (m), optional
``v:<dof>`` (m/s) and ``a:<dof>`` (m/s^2).  Inputs are piecewise linear between
samples.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._files import atomic_write_text
from ._model import ModalROM

FORMAT = "modal-rom/1"
_KNOWN = {"format", "dofs", "omega", "zeta", "phi", "quadratic", "cubic", "meta"}


def model_to_dict(model: ModalROM) -> dict:
    def arr(x):
        return None if x is None else np.asarray(x, dtype=float).tolist()

    out = {
        "format": FORMAT,
        "dofs": list(model.dofs),
        "omega": arr(model.omega),
        "zeta": arr(model.zeta),
        "phi": arr(model.phi),
    }
    if model.quadratic is not None:
        out["quadratic"] = arr(model.quadratic)
    if model.cubic is not None:
        out["cubic"] = arr(model.cubic)
    meta = model.meta
    extra = meta.pop("extra_fields", {})
    if meta:
        out["meta"] = meta
    out.update(extra)
    return out


def model_from_dict(data: dict, source: str = "model") -> ModalROM:
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a JSON object, got {type(data).__name__}")
    fmt = data.get("format")
    if fmt != FORMAT:
        raise ValueError(f"{source}: format must be {FORMAT!r}, got {fmt!r}")
    for key in ("dofs", "omega", "zeta", "phi"):
        if key not in data:
            raise ValueError(f"{source}: missing required key {key!r}")
    meta = dict(data.get("meta") or {})
    extra = {k: v for k, v in data.items() if k not in _KNOWN}
    if extra:
        meta["extra_fields"] = extra

    def arr(key, ndim):
        try:
            a = np.asarray(data[key], dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{source}: {key!r} must be a numeric array: {exc}") from None
        if a.ndim != ndim:
            raise ValueError(f"{source}: {key!r} must be {ndim}-D, got shape {a.shape}")
        return a

    phi = np.asarray(data["phi"], dtype=float)
    if phi.ndim == 1:  # a single mode written as one value per DOF is ambiguous; require 2-D
        raise ValueError(f"{source}: 'phi' must be a list of rows, one per DOF, each with one value per mode")
    return ModalROM(
        arr("omega", 1),
        arr("zeta", 1),
        phi,
        list(data["dofs"]),
        arr("quadratic", 2) if data.get("quadratic") is not None else None,
        arr("cubic", 2) if data.get("cubic") is not None else None,
        meta=meta,
    )


def save_model(path, model: ModalROM, overwrite: bool = False) -> Path:
    """Write ``model`` as ``modal-rom/1`` JSON (atomically)."""
    return atomic_write_text(path, json.dumps(model_to_dict(model), indent=1) + "\n", overwrite)


def load_model(path) -> ModalROM:
    """Read a ``modal-rom/1`` JSON file."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    return model_from_dict(data, str(path))


# ---------------------------------------------------------------- recordings
_PREFIXES = ("u", "y", "v", "a")


@dataclass
class Recording:
    """Time series at named DOFs (SI units).  Channels map DOF name -> array."""

    t: np.ndarray
    inputs: dict[str, np.ndarray] = field(default_factory=dict)  # u:<dof>, N
    outputs: dict[str, np.ndarray] = field(default_factory=dict)  # y:<dof>, m
    velocities: dict[str, np.ndarray] = field(default_factory=dict)  # v:<dof>, m/s
    accelerations: dict[str, np.ndarray] = field(default_factory=dict)  # a:<dof>, m/s^2
    comments: list[str] = field(default_factory=list)

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float)
        if self.t.ndim != 1 or self.t.size < 2:
            raise ValueError(f"recording needs at least 2 time samples in 't', got shape {self.t.shape}")
        if not np.all(np.isfinite(self.t)):
            raise ValueError("column 't' contains NaN or inf")
        steps = np.diff(self.t)
        if np.any(steps <= 0):
            raise ValueError("column 't' must be strictly increasing")
        if np.max(np.abs(steps - steps.mean())) > 1e-6 * steps.mean() + 1e-12:
            raise ValueError(
                f"column 't' must be uniformly sampled; steps range {steps.min():.6g}..{steps.max():.6g} s"
            )
        for kind, chans in self._groups():
            for dof, x in list(chans.items()):
                x = np.asarray(x, dtype=float)
                if x.shape != self.t.shape:
                    raise ValueError(f"channel {kind}:{dof} has {x.shape} samples, 't' has {self.t.shape}")
                if not np.all(np.isfinite(x)):
                    raise ValueError(f"channel {kind}:{dof} contains NaN or inf")
                chans[dof] = x

    def _groups(self):
        return (("u", self.inputs), ("y", self.outputs), ("v", self.velocities), ("a", self.accelerations))

    @property
    def dt(self) -> float:
        return float((self.t[-1] - self.t[0]) / (self.t.size - 1))

    def check_dofs(self, dofs) -> None:
        """Raise if a channel names a DOF that is not in ``dofs``."""
        dofs = set(dofs)
        for kind, chans in self._groups():
            unknown = sorted(set(chans) - dofs)
            if unknown:
                raise ValueError(f"recording channel(s) {[f'{kind}:{d}' for d in unknown]} name DOFs not in the model {sorted(dofs)}")

    def force_matrix(self, dofs) -> np.ndarray:
        """Forces as (T, n_dof) in the order of ``dofs``; DOFs without u: carry none."""
        self.check_dofs(dofs)
        out = np.zeros((self.t.size, len(dofs)))
        for i, d in enumerate(dofs):
            if d in self.inputs:
                out[:, i] = self.inputs[d]
        return out


def read_recording(path) -> Recording:
    """Read a recording CSV (see module docstring for the columns)."""
    path = Path(path)
    text = path.read_text()
    comments, lines = [], []
    for line in text.splitlines():
        if line.startswith("#"):
            comments.append(line[1:].strip())
        elif line.strip():
            lines.append(line)
    if not lines:
        raise ValueError(f"{path}: no header line found")
    reader = csv.reader(io.StringIO("\n".join(lines)))
    header = [h.strip() for h in next(reader)]
    if "t" not in header:
        raise ValueError(f"{path}: missing time column 't' (header: {header})")
    if len(set(header)) != len(header):
        raise ValueError(f"{path}: duplicate column names in header {header}")
    rows = list(reader)
    try:
        data = np.array([[float(v) for v in row] for row in rows], dtype=float)
    except ValueError as exc:
        raise ValueError(f"{path}: non-numeric value ({exc})") from None
    if data.ndim != 2 or data.shape[0] < 2:
        raise ValueError(f"{path}: a recording needs at least 2 rows of samples, got {len(rows)}")
    if data.shape[1] != len(header):
        raise ValueError(f"{path}: rows have {data.shape[1]} values but the header has {len(header)} columns")
    rec = {"u": {}, "y": {}, "v": {}, "a": {}}
    for j, name in enumerate(header):
        if name == "t":
            continue
        kind, sep, dof = name.partition(":")
        if not sep or kind not in rec or not dof:
            raise ValueError(f"{path}: unknown column {name!r}; expected t, u:<dof>, y:<dof>, v:<dof> or a:<dof>")
        rec[kind][dof] = data[:, j]
    try:
        return Recording(data[:, header.index("t")], rec["u"], rec["y"], rec["v"], rec["a"], comments)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def write_recording(path, rec: Recording, overwrite: bool = False) -> Path:
    """Write a recording CSV atomically (full float64 precision)."""
    cols = [("t", rec.t)]
    for kind, chans in rec._groups():
        cols += [(f"{kind}:{d}", x) for d, x in chans.items()]
    buf = io.StringIO()
    for c in rec.comments:
        buf.write(f"# {c}\n")
    buf.write(",".join(name for name, _ in cols) + "\n")
    stacked = np.column_stack([x for _, x in cols])
    for row in stacked:
        buf.write(",".join(repr(float(v)) if math.isfinite(v) else "nan" for v in row) + "\n")
    return atomic_write_text(path, buf.getvalue(), overwrite)
