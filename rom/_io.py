"""File formats: ``modal-rom/1`` (JSON) models and recording CSV files.

modal-rom/1::

    {"format": "modal-rom/1", "dofs": [...], "omega": [...] (rad/s), "zeta": [...],
     "phi": [[...] per dof], "quadratic": [[...] per mode] (optional),
     "cubic": [[...] per mode] (optional), "meta": {...} (optional)}

Unknown top-level keys are kept in ``meta["extra_fields"]`` on load so that later
minor additions (e.g. ``extra_forces``) never make an old reader fail.

Optional ``sensors`` block (an addition old readers keep in ``meta["extra_fields"]``):
measurement points that are not model DOFs, each with its mode-shape row (one value
per mode, same normalisation as ``phi``), so recordings may carry ``y:``/``v:``/``a:``
channels there::

    "sensors": {"p07:z": [0.12, -0.31], ...}

:func:`sensor_rows` reads it; :func:`read_sensors` reads the same rows from a sensor CSV
(header ``name`` then one column per mode, one sensor per line).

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
import re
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


def _numeric(value, where: str, ndim: int):
    """A nested list of JSON numbers as a float array of ``ndim`` dimensions (rectangular, finite).

    Strings, booleans and ragged rows are refused (numpy would coerce "1.5" or True silently)."""
    def check(v, depth, idx):
        if depth == ndim:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"{where}{idx} must be a number, got {v!r}")
            if not math.isfinite(v):
                raise ValueError(f"{where}{idx} must be finite, got {v!r}")
            return
        if not isinstance(v, list):
            raise ValueError(f"{where}{idx} must be a list ({ndim}-D array of numbers), got {v!r}")
        for i, x in enumerate(v):
            check(x, depth + 1, f"{idx}[{i}]")

    check(value, 0, "")
    try:
        a = np.asarray(value, dtype=float)
    except ValueError:
        a = None
    if a is None or a.ndim != ndim:
        lengths = sorted({len(r) for r in value if isinstance(r, list)}) if ndim == 2 else []
        raise ValueError(f"{where} must be a rectangular {ndim}-D array of numbers"
                         + (f" (rows of lengths {lengths})" if len(lengths) > 1 else ""))
    return a


def model_from_dict(data: dict, source: str = "model") -> ModalROM:
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a JSON object, got {type(data).__name__}")
    fmt = data.get("format")
    if fmt != FORMAT:
        raise ValueError(f"{source}: format must be {FORMAT!r}, got {fmt!r}")
    for key in ("dofs", "omega", "zeta", "phi"):
        if key not in data:
            raise ValueError(f"{source}: missing required key {key!r}")
    dofs = data["dofs"]
    if not isinstance(dofs, list) or not dofs or not all(isinstance(d, str) and d for d in dofs):
        # a string is never split into characters
        raise ValueError(f"{source}: 'dofs' must be a non-empty list of DOF-name strings, got {dofs!r}")
    if data.get("meta") is not None and not isinstance(data["meta"], dict):
        raise ValueError(f"{source}: 'meta' must be a JSON object, got {type(data['meta']).__name__}")
    meta = dict(data.get("meta") or {})
    extra = {k: v for k, v in data.items() if k not in _KNOWN}
    if extra:
        meta["extra_fields"] = extra
    arrays = {}
    for key, ndim in (("omega", 1), ("zeta", 1), ("phi", 2), ("quadratic", 2), ("cubic", 2)):
        if data.get(key) is not None:
            if key == "phi" and isinstance(data[key], list) and data[key] and not isinstance(data[key][0], list):
                raise ValueError(f"{source}: 'phi' must be a list of rows, one per DOF, each with one value per mode")
            arrays[key] = _numeric(data[key], f"{source}: {key!r}", ndim)
    try:
        return ModalROM(arrays["omega"], arrays["zeta"], arrays["phi"], list(dofs), arrays.get("quadratic"),
                        arrays.get("cubic"), meta=meta)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{source}: {exc}") from None


def read_text(path, what: str = "file") -> str:
    """A UTF-8 text file (a byte-order mark is dropped; CRLF and LF both end lines)."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory, expected a {what}")
    try:
        return path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text (byte {exc.start}); expected a {what}") from None


def read_json(path, what: str = "JSON file"):
    """Parsed JSON of ``path`` (UTF-8, BOM allowed); a syntax error names the file, line and column."""
    text = read_text(path, what)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno}); "
                         f"expected a {what}") from None
    except RecursionError:
        raise ValueError(f"{path}: JSON nested too deeply; expected a {what}") from None


def save_model(path, model: ModalROM, overwrite: bool = False) -> Path:
    """Write ``model`` as ``modal-rom/1`` JSON (atomically)."""
    return atomic_write_text(path, json.dumps(model_to_dict(model), indent=1) + "\n", overwrite)


def load_model(path) -> ModalROM:
    """Read a ``modal-rom/1`` JSON file."""
    return model_from_dict(read_json(path, "modal-rom/1 model"), str(path))


# ---------------------------------------------------------------- sensors (non-DOF measurement points)
SENSORS_FIELD = "sensors"


def check_sensor_rows(rows: dict, model: ModalROM, source: str) -> dict:
    """``rows`` (name -> row) checked against ``model``: names not model DOFs, one finite value per mode."""
    out = {}
    for name, row in rows.items():
        if name in model.dofs:
            raise ValueError(f"{source}: sensor {name!r} is a model DOF (its row is phi's); sensors are points that "
                             f"are not model DOFs")
        r = np.asarray(row, dtype=float)
        if r.shape != (model.n_modes,) or not np.all(np.isfinite(r)):
            raise ValueError(f"{source}: sensor {name!r} has mode-shape row {r.tolist()}; expected one finite "
                             f"value per mode ({model.n_modes})")
        out[name] = r
    return out


def sensor_rows(model: ModalROM, source: str = "model") -> dict:
    """Sensor name -> mode-shape row (l,) from the model file's optional ``sensors`` block ({} if none)."""
    block = (model.meta.get("extra_fields") or {}).get(SENSORS_FIELD)
    if block is None:
        return {}
    if not isinstance(block, dict) or not all(isinstance(k, str) and k for k in block):
        raise ValueError(f"{source}: {SENSORS_FIELD!r} must be an object mapping sensor names to mode-shape rows, "
                         f'e.g. {{"p07:z": [0.12, -0.31]}} (one value per mode)')
    rows = {k: _numeric(v, f"{source}: {SENSORS_FIELD}[{k!r}]", 1) for k, v in block.items()}
    return check_sensor_rows(rows, model, source)


def read_sensors(path, model: ModalROM) -> dict:
    """Sensor name -> mode-shape row (l,) from a sensor CSV: header ``name`` then one column per mode.

    ``#`` comment lines are skipped; errors name the file, the line and the expected form.
    """
    expected = f"'name' then {model.n_modes} mode columns (one value per mode of the model)"
    _, lines, parsed, header = csv_table(path, read_text(path, "sensor CSV"), expected)
    if not header or header[0] != "name" or len(header) != model.n_modes + 1:
        raise ValueError(f"{path}: header line {lines[0][0]} is {','.join(header)!r}; expected {expected}")
    out = {}
    for (lineno, _), row in zip(lines[1:], parsed[1:]):
        if len(row) != len(header):
            raise ValueError(f"{path}: line {lineno} has {len(row)} values; expected {expected}")
        name = row[0].strip()
        if not name:
            raise ValueError(f"{path}: line {lineno} has no sensor name in column 'name'")
        if name in out:
            raise ValueError(f"{path}: line {lineno} repeats sensor {name!r}")
        out[name] = numeric_table(path, header[1:], [row[1:]], [lineno])[0]
    if not out:
        raise ValueError(f"{path}: no sensor lines after the header (expected {expected})")
    return check_sensor_rows(out, model, str(path))


# ---------------------------------------------------------------- recordings
_PREFIXES = ("u", "y", "v", "a")
# Per-step solver flags written by ``python -m rom simulate`` when a solve fails (read back, never required).
DIAGNOSTIC_COLUMNS = ("converged", "newton_iterations", "residual")


_NUMBER = re.compile(r"[+-]?(\d*)(?:\.(\d*))?(?:[eE]([+-]?\d+))?")


def printed_units(texts, values) -> np.ndarray:
    """Unit in the last printed digit of each value of a column, as the column's format implies.

    A fixed-decimals format (``%.6f``: some value keeps a trailing zero) has the unit of its
    decimals; a significant-digits format (``%.9g``, which strips trailing zeros) has
    10^(exponent - S + 1) with S the most significant digits any value shows, so "0.5"
    next to "33.3366667" counts as known to 9 digits, not to 0.1.
    """
    own, sig, fixed = [], [], False
    for text in texts:
        m = _NUMBER.fullmatch(text.strip())
        if m is None:
            own.append(0.0)
            sig.append(0)
            continue
        ip, frac, ex = m.group(1) or "", m.group(2) or "", int(m.group(3) or 0)
        fixed |= frac.endswith("0")
        own.append(10.0 ** (ex - len(frac)))
        sig.append(len((ip + frac).lstrip("0")))
    own = np.asarray(own)
    values = np.asarray(values, float)
    if fixed:
        return own
    s_max = max(max(sig), 1)
    with np.errstate(divide="ignore"):
        lead = np.floor(np.log10(np.abs(values)))
    by_sig = np.where(values == 0, 0.0, 10.0 ** (lead - s_max + 1))
    return np.minimum(own, by_sig)


def uniform_time(t, units=None, rows=None, source: str = "recording"):
    """(t0 + k dt, note) for a time column that is uniform within its printed precision.

    ``units[k]`` is the unit in the last printed digit of ``t[k]`` (0 for values known
    exactly); ``rows[k]`` the file line of sample k, for messages.  Rounding to the printed
    digits is accepted and regularised (``note`` says by how much; None when the column is
    uniform to 1e-6 of the step); a gap, a repeated sample or jitter beyond the printed
    precision raises ``ValueError`` naming the first offending row.
    """
    t = np.asarray(t, dtype=float)
    n = t.size
    units = np.zeros(n) if units is None else np.asarray(units, float)
    where = (lambda k: f"line {rows[k]}") if rows is not None else (lambda k: f"sample {k}")
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        kind = "repeats the previous time" if steps[k - 1] == 0 else "goes back in time"
        raise ValueError(f"{source}: column 't' must be strictly increasing; {where(k)} (t = {float(t[k])!r} s) {kind} "
                         f"(t = {float(t[k - 1])!r} s at {where(k - 1)})")
    dt_med, dt_span = float(np.median(steps)), float((t[-1] - t[0]) / (n - 1))
    noise = 1e-6 * dt_med + 8 * np.finfo(float).eps * float(np.max(np.abs(t)))
    u_max = float(np.max(units))
    # the reference step: the span's mean step (accurate) unless a gap or repeat biases it, then the median
    if abs(dt_span - dt_med) <= u_max + noise:
        dt, u_ref = dt_span, float(units[0] + units[-1]) / (n - 1)
    else:
        dt, u_ref = dt_med, u_max
    # one step: each end may be off by half its last printed digit (a time printed coarser than a tenth of
    # the step carries no timing), a gap is a whole step off
    tol_step = np.minimum(0.5 * (units[1:] + units[:-1]) * 1.001 + u_ref + noise, 0.1 * dt)
    off = np.flatnonzero(np.abs(steps - dt) > tol_step)
    if off.size:
        k = int(off[0]) + 1
        what = "a gap (missing samples)" if steps[k - 1] > 1.5 * dt else "jitter beyond the printed precision"
        raise ValueError(
            f"{source}: column 't' must be uniformly sampled; {where(k)} (t = {float(t[k])!r} s) is {steps[k - 1]:.9g} s "
            f"after the previous sample, the step elsewhere is {dt:.9g} s: {what}"
            + (f" (printed to {units[k]:.3g} s)" if units[k] else "")
        )
    k_idx = np.arange(n, dtype=float)
    slope = float(np.sum(k_idx * (t - t[0])) / np.sum(k_idx * k_idx))
    regular = t[0] + k_idx * slope
    dev = np.abs(t - regular)
    tol = np.minimum(0.5 * (units + units[0]) + 0.75 * (u_max + units[0]) + noise, 0.1 * dt)
    drift = np.flatnonzero(dev > tol)
    if drift.size:
        k = int(drift[0])
        raise ValueError(f"{source}: column 't' must be uniformly sampled; {where(k)} (t = {float(t[k])!r} s) is "
                         f"{dev[k]:.3g} s off the uniform grid t0 + k*{slope:.9g} s (drift or jitter beyond the "
                         "printed precision)")
    if float(np.max(dev)) <= noise:
        return t, None
    note = (f"{source}: column 't' is uniform within its printed precision (to {u_max:.3g} s; largest deviation "
            f"{float(np.max(dev)):.3g} s = {float(np.max(dev)) / slope:.2g} of the step); regularised to t0 + k*dt, "
            f"dt = {slope:.12g} s")
    return regular, note


@dataclass
class Recording:
    """Time series at named DOFs (SI units).  Channels map DOF name -> array.

    ``diagnostics`` holds optional per-sample solver flags (``converged``,
    ``newton_iterations``, ``residual``), written by ``simulate`` when a solve failed.
    """

    t: np.ndarray
    inputs: dict[str, np.ndarray] = field(default_factory=dict)  # u:<dof>, N
    outputs: dict[str, np.ndarray] = field(default_factory=dict)  # y:<dof>, m
    velocities: dict[str, np.ndarray] = field(default_factory=dict)  # v:<dof>, m/s
    accelerations: dict[str, np.ndarray] = field(default_factory=dict)  # a:<dof>, m/s^2
    comments: list[str] = field(default_factory=list)
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float)
        if self.t.ndim != 1 or self.t.size < 2:
            raise ValueError(f"recording needs at least 2 time samples in 't', got shape {self.t.shape}")
        if not np.all(np.isfinite(self.t)):
            raise ValueError(f"column 't' contains NaN or inf (sample {int(np.flatnonzero(~np.isfinite(self.t))[0])})")
        uniform_time(self.t, source="recording")
        for kind, chans in self._groups():
            for dof, x in list(chans.items()):
                if not isinstance(dof, str) or not dof:
                    raise TypeError(f"channel names must be non-empty DOF-name strings, got {dof!r}")
                x = np.asarray(x, dtype=float)
                if x.shape != self.t.shape:
                    raise ValueError(f"channel {kind}:{dof} has {x.shape} samples, 't' has {self.t.shape}")
                if not np.all(np.isfinite(x)):
                    raise ValueError(f"channel {kind}:{dof} contains NaN or inf (sample "
                                     f"{int(np.flatnonzero(~np.isfinite(x))[0])})")
                chans[dof] = x
        for name, x in list(self.diagnostics.items()):
            if name not in DIAGNOSTIC_COLUMNS:
                raise ValueError(f"unknown diagnostic column {name!r}; expected one of {DIAGNOSTIC_COLUMNS}")
            x = np.asarray(x, dtype=float)
            if x.shape != self.t.shape:
                raise ValueError(f"diagnostic column {name} has {x.shape} samples, 't' has {self.t.shape}")
            self.diagnostics[name] = x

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
                raise ValueError(
                    f"recording channel(s) {[f'{kind}:{d}' for d in unknown]} name DOFs not in the model {sorted(dofs)}"
                )

    def force_matrix(self, dofs) -> np.ndarray:
        """Forces as (T, n_dof) in the order of ``dofs``; DOFs without u: carry none."""
        self.check_dofs(dofs)
        out = np.zeros((self.t.size, len(dofs)))
        for i, d in enumerate(dofs):
            if d in self.inputs:
                out[:, i] = self.inputs[d]
        return out




def csv_table(path, text: str, expected: str):
    """Split a CSV text into ``#`` comments, the numbered non-blank lines, the parsed rows and the header.

    Returns (comments, [(line number, line)], rows incl. the header, stripped header names); ``expected``
    names the columns for the message when there is no header."""
    comments, lines = [], []
    for lineno, line in enumerate(text.splitlines(), 1):
        if line.startswith("#"):
            comments.append(line[1:].strip())
        elif line.strip():
            lines.append((lineno, line))
    if not lines:
        raise ValueError(f"{path}: no header line found (expected {expected})")
    try:
        parsed = list(csv.reader(line for _, line in lines))
    except csv.Error as exc:
        raise ValueError(f"{path}: not a CSV table ({exc})") from None
    return comments, lines, parsed, [h.strip() for h in parsed[0]]

def numeric_table(path, header, rows, line_numbers, allow_nonfinite=()) -> np.ndarray:
    """The rows of a CSV table as a float array (rows x columns); errors name the file, line and column.

    ``line_numbers``: the file's line number of each row; columns in ``allow_nonfinite`` may hold NaN/inf."""
    data = np.empty((len(rows), len(header)))
    for i, (row, lineno) in enumerate(zip(rows, line_numbers)):
        if len(row) != len(header):
            raise ValueError(f"{path}: line {lineno} has {len(row)} values but the header has {len(header)} "
                             f"columns ({', '.join(header)})")
        for j, v in enumerate(row):
            try:
                x = float(v)
            except ValueError:
                raise ValueError(f"{path}: line {lineno}, column {header[j]!r}: non-numeric value {v.strip()!r}; "
                                 "expected a number") from None
            if not math.isfinite(x) and header[j] not in allow_nonfinite:
                raise ValueError(f"{path}: line {lineno}, column {header[j]!r}: {v.strip()!r} is not finite "
                                 "(NaN or inf); expected a number")
            data[i, j] = x
    return data

def read_recording(path) -> Recording:
    """Read a recording CSV (see module docstring for the columns).

    UTF-8 with or without a byte-order mark, LF or CRLF line ends.  A time column
    printed with few digits is accepted when it is uniform within its printed
    precision and regularised to t0 + k dt (a ``UserWarning`` says so).  Errors name
    the file, the line and the column.
    """
    import warnings

    path = Path(path)
    text = read_text(path, "recording CSV (t, u:<dof>, y:<dof>, ...)")
    comments, lines, parsed, header = csv_table(path, text, "t, u:<dof>, y:<dof>, v:<dof>, a:<dof> columns")
    if "t" not in header:
        raise ValueError(f"{path}: line {lines[0][0]}: missing time column 't' (header: {header})")
    if len(set(header)) != len(header):
        raise ValueError(f"{path}: line {lines[0][0]}: duplicate column names in header {header}")
    rec = {"u": {}, "y": {}, "v": {}, "a": {}}
    for name in header:
        kind, sep, dof = name.partition(":")
        if name != "t" and name not in DIAGNOSTIC_COLUMNS and (not sep or kind not in rec or not dof.strip()):
            raise ValueError(f"{path}: line {lines[0][0]}: unknown column {name!r}; expected t, u:<dof>, y:<dof>, "
                             "v:<dof> or a:<dof>")
    rows = parsed[1:]
    if len(rows) < 2:
        raise ValueError(f"{path}: a recording needs at least 2 rows of samples, got {len(rows)}")
    data = numeric_table(path, header, rows, [ln for ln, _ in lines[1:]], allow_nonfinite=DIAGNOSTIC_COLUMNS)
    j_t = header.index("t")
    units = printed_units([row[j_t] for row in rows], data[:, j_t])
    t, note = uniform_time(data[:, j_t], units, [ln for ln, _ in lines[1:]], str(path))
    if note:
        warnings.warn(note, UserWarning, stacklevel=2)
        comments = comments + [note]
    diagnostics = {}
    for j, name in enumerate(header):
        if name == "t":
            continue
        if name in DIAGNOSTIC_COLUMNS:
            diagnostics[name] = data[:, j]
            continue
        kind, _, dof = name.partition(":")
        rec[kind][dof] = data[:, j]
    try:
        return Recording(t, rec["u"], rec["y"], rec["v"], rec["a"], comments, diagnostics)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def write_recording(path, rec: Recording, overwrite: bool = False) -> Path:
    """Write a recording CSV atomically (full float64 precision)."""
    cols = [("t", rec.t)]
    for kind, chans in rec._groups():
        cols += [(f"{kind}:{d}", x) for d, x in chans.items()]
    cols += [(name, x) for name, x in rec.diagnostics.items()]
    buf = io.StringIO()
    for c in rec.comments:
        buf.write(f"# {c}\n")
    buf.write(",".join(name for name, _ in cols) + "\n")
    stacked = np.column_stack([x for _, x in cols])
    for row in stacked:
        buf.write(",".join(repr(float(v)) if math.isfinite(v) else "nan" for v in row) + "\n")
    return atomic_write_text(path, buf.getvalue(), overwrite)
