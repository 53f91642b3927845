"""Frequency-response data: the exchange format of modal tests.

``FRFData`` holds H[o, i, f] (complex) from input DOF i to output DOF o on a
uniform frequency axis in Hz, of one declared kind:

* ``receptance``  displacement / force  (m/N)
* ``mobility``    velocity / force      (m/s/N) = i w * receptance
* ``accelerance`` acceleration / force  (m/s^2/N) = -w^2 * receptance

``units_note`` says how the values were brought to SI when they were read
(e.g. from a UFF file in g/N); empty when nothing was converted or stated.

NPZ files use keys ``freq``, ``frf``, ``outputs``, ``inputs``, ``kind`` and, when
set, ``units_note`` (strings stored as plain unicode arrays: read with
``allow_pickle=False``).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._files import atomic_write_bytes

KINDS = ("receptance", "mobility", "accelerance")
_POWER = {"receptance": 0, "mobility": 1, "accelerance": 2}


@dataclass(frozen=True)
class FRFData:
    freq: np.ndarray  # (n_freq,) Hz, uniform, increasing
    frf: np.ndarray  # (n_out, n_in, n_freq) complex
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]
    kind: str = "receptance"
    units_note: str = ""  # how the values were converted to SI on reading ("" : nothing stated)

    def __post_init__(self):
        freq = np.asarray(self.freq, dtype=float)
        frf = np.asarray(self.frf, dtype=complex)
        object.__setattr__(self, "freq", freq)
        object.__setattr__(self, "frf", frf)
        object.__setattr__(self, "outputs", tuple(str(o) for o in self.outputs))
        object.__setattr__(self, "inputs", tuple(str(i) for i in self.inputs))
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if freq.ndim != 1 or freq.size < 2:
            raise ValueError(f"freq must be a 1-D axis with at least 2 points (Hz), got shape {freq.shape}")
        if not np.all(np.isfinite(freq)):
            raise ValueError("freq contains NaN or inf")
        steps = np.diff(freq)
        if np.any(steps <= 0):
            raise ValueError("freq must be strictly increasing")
        if np.max(np.abs(steps - steps.mean())) > 1e-6 * steps.mean():
            raise ValueError("freq must be uniformly spaced")
        expected = (len(self.outputs), len(self.inputs), freq.size)
        if frf.shape != expected:
            raise ValueError(
                f"frf must have shape (n_out, n_in, n_freq) = {expected} to match outputs, inputs and freq, got {frf.shape}"
            )
        if not np.all(np.isfinite(frf)):
            raise ValueError("frf contains NaN or inf")

    @property
    def omega(self) -> np.ndarray:
        return 2 * np.pi * self.freq

    def to_kind(self, kind: str) -> "FRFData":
        """Convert between receptance, mobility and accelerance (multiply by (i w)^k)."""
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        power = _POWER[kind] - _POWER[self.kind]
        iw = 1j * self.omega
        with np.errstate(divide="ignore", invalid="ignore"):
            factor = iw**power
        if power < 0 and self.freq[0] == 0:
            raise ValueError(f"cannot convert {self.kind} to {kind} at 0 Hz (division by zero); drop the DC line first")
        return FRFData(self.freq, self.frf * factor, self.outputs, self.inputs, kind, self.units_note)

    def band(self, fmin=None, fmax=None) -> "FRFData":
        lo = self.freq[0] if fmin is None else fmin
        hi = self.freq[-1] if fmax is None else fmax
        if lo >= hi:
            raise ValueError(f"fmin must be < fmax, got fmin={lo} Hz, fmax={hi} Hz")
        sel = (self.freq >= lo) & (self.freq <= hi)
        if sel.sum() < 2:
            raise ValueError(f"band {lo}..{hi} Hz holds fewer than 2 frequency lines")
        return FRFData(self.freq[sel], self.frf[..., sel], self.outputs, self.inputs, self.kind, self.units_note)


def save_frf_npz(path, data: FRFData, overwrite: bool = False) -> Path:
    buf = io.BytesIO()
    np.savez(
        buf,
        freq=data.freq,
        frf=data.frf,
        outputs=np.array(data.outputs, dtype=str),
        inputs=np.array(data.inputs, dtype=str),
        kind=np.array(data.kind),
        # pyright checks a ** dict against every keyword of savez (allow_pickle: bool); this one names an array
        **({"units_note": np.array(data.units_note)} if data.units_note else {}),  # pyright: ignore[reportArgumentType]
    )
    return atomic_write_bytes(path, buf.getvalue(), overwrite)


def load_frf_npz(path) -> FRFData:
    """Read an FRF NPZ (keys freq, frf, outputs, inputs, kind) without pickles; errors name the file and key."""
    import zipfile

    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory, expected an FRF .npz file")
    need = "keys freq (Hz), frf (complex n_out x n_in x n_freq), outputs, inputs (DOF names), kind"
    try:
        z = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        raise ValueError(
            f"{path}: not an NPZ archive of plain arrays ({type(exc).__name__}); expected {need}"
        ) from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: a single .npy array, not an NPZ archive; expected {need}")
    with z:
        missing = {"freq", "frf", "outputs", "inputs", "kind"} - set(z.files)
        if missing:
            raise ValueError(f"{path}: missing keys {sorted(missing)} (need {need})")
        arrays = {}
        for key in ("freq", "frf", "outputs", "inputs", "kind", *(["units_note"] if "units_note" in z.files else [])):
            try:
                arrays[key] = z[key]
            except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
                raise ValueError(f"{path}: key {key!r} is not a plain array ({type(exc).__name__}: "
                                 f"{' '.join(str(exc).split())[:120]}); expected {need}") from None
    for key in ("outputs", "inputs"):
        a = arrays[key]
        if a.dtype.kind != "U" or a.ndim != 1:
            raise ValueError(f"{path}: {key!r} must be a 1-D array of DOF-name strings, got dtype {a.dtype}, "
                             f"shape {a.shape}")
    if arrays["kind"].dtype.kind != "U" or arrays["kind"].ndim != 0:
        raise ValueError(f"{path}: 'kind' must be one string ({', '.join(KINDS)}), got {arrays['kind']!r}")
    for key in ("freq", "frf"):
        if arrays[key].dtype.kind not in "iufc":
            raise ValueError(f"{path}: {key!r} must be numeric, got dtype {arrays[key].dtype}")
    if arrays["freq"].dtype.kind == "c":
        raise ValueError(f"{path}: 'freq' must be real (Hz), got complex")
    note = str(arrays["units_note"]) if "units_note" in arrays else ""
    try:
        return FRFData(arrays["freq"], arrays["frf"], tuple(arrays["outputs"].tolist()),
                       tuple(arrays["inputs"].tolist()), str(arrays["kind"]), note)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{path}: {exc}") from None
