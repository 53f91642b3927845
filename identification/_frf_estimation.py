"""FRF estimation from time recordings: H1, H2, Hv with Welch averaging and coherence.

Segments of ``nperseg`` samples (window, ``overlap`` fraction) from one or more
records are Fourier transformed and averaged into the auto/cross spectral
matrices by ``scipy.signal.csd`` (n = number of segments)

    Gxx (n_in, n_in),  Gyx (n_out, n_in),  Gyy (n_out,)      per frequency line

and (multiple inputs allowed, the inputs must be partly uncorrelated so that
Gxx is invertible):

* H1 = Gyx Gxx^-1          unbiased with noise on the outputs (the usual choice)
* H2 = Gyy / Gxy (one input only), unbiased with noise on the input
* Hv per output: eigenvector of the smallest eigenvalue of [[Gxx, Gxy], [Gyx, Gyy]]
  (total least squares; noise on inputs and outputs alike)

``coherence`` is the multiple coherence of every output with all inputs,
Gyx Gxx^-1 Gxy / Gyy (the ordinary coherence for one input).  Window scaling
cancels in every ratio.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal

import rom
from rom import FRFData

_RESPONSE = {"displacement": ("outputs", "receptance"), "velocity": ("velocities", "mobility"),
             "acceleration": ("accelerations", "accelerance")}


@dataclass(frozen=True)
class FRFEstimate:
    h1: FRFData
    h2: FRFData | None  # one input only
    hv: FRFData
    coherence: np.ndarray  # (n_out, n_freq) multiple coherence
    n_segments: int
    freq: np.ndarray

    def get(self, estimator: str) -> FRFData:
        est = {"h1": self.h1, "h2": self.h2, "hv": self.hv}.get(estimator.lower())
        if est is None:
            if estimator.lower() == "h2":
                raise ValueError("H2 is defined for a single input only; use 'h1' or 'hv'")
            raise ValueError(f"estimator must be 'h1', 'h2' or 'hv', got {estimator!r}")
        return est


def _spectra(x, y, nperseg, step, win, fs):
    """Segment-summed spectra of one record: Gxx (F, n_i, n_i), Gyx (F, n_o, n_i), Gyy (F, n_o), n_seg.

    ``scipy.signal.csd`` (segments of ``nperseg`` every ``step`` samples, constant detrend, window)
    averages conj(A) B over the segments with a density scaling; times the segment count it is the
    sum over segments up to that scaling, which is the same for every line's Gxx, Gyx, Gyy and so
    cancels in H1, H2, Hv and the coherence.  Sums (not means) weight records by their segments.
    """
    if x.shape[-1] < nperseg:
        raise ValueError(f"a record has {x.shape[-1]} samples, fewer than nperseg={nperseg}")
    n_seg = (x.shape[-1] - nperseg) // step + 1
    kw: dict[str, Any] = dict(fs=fs, window=win, nperseg=nperseg, noverlap=nperseg - step, detrend="constant", axis=-1)
    _, gxx = scipy.signal.csd(x[None, :, :], x[:, None, :], **kw)  # [i, j] = sum X_i conj(X_j)
    _, gyx = scipy.signal.csd(x[None, :, :], y[:, None, :], **kw)  # [o, j] = sum Y_o conj(X_j)
    _, gyy = scipy.signal.csd(y, y, **kw)
    return (n_seg * np.moveaxis(gxx, -1, 0), n_seg * np.moveaxis(gyx, -1, 0), n_seg * np.moveaxis(np.real(gyy), -1, 0),
            n_seg)


def _from_recordings(records, inputs, outputs, response):
    if isinstance(records, rom.Recording):
        records = [records]
    if response not in _RESPONSE:
        raise ValueError(f"response must be one of {list(_RESPONSE)}, got {response!r}")
    group, kind = _RESPONSE[response]
    first = records[0]
    outputs = list(getattr(first, group)) if outputs is None else list(outputs)
    inputs = list(first.inputs) if inputs is None else list(inputs)
    if not outputs or not inputs:
        raise ValueError(
            f"recordings need u: input and {response} output channels (got inputs {inputs}, outputs {outputs})"
        )
    dt = first.dt
    xs, ys = [], []
    for k, rec in enumerate(records):
        if not isinstance(rec, rom.Recording):
            raise TypeError(f"records[{k}] must be a rom.Recording, got {type(rec).__name__}")
        if abs(rec.dt - dt) > 1e-9 * dt:
            raise ValueError(f"records[{k}] has dt={rec.dt} s, records[0] has {dt} s; resample first")
        chans = getattr(rec, group)
        missing = [o for o in outputs if o not in chans]
        if missing:
            raise ValueError(f"records[{k}] lacks {response} channel(s) {missing}")
        # an input channel absent from a record carried no force in that run (e.g. the other hammer point)
        xs.append(np.stack([rec.inputs.get(i, np.zeros_like(rec.t)) for i in inputs]))
        ys.append(np.stack([chans[o] for o in outputs]))
    return xs, ys, dt, tuple(inputs), tuple(outputs), kind


def estimate_frf(
    records=None,
    *,
    x=None,
    y=None,
    dt=None,
    inputs=None,
    outputs=None,
    response: str = "displacement",
    kind: str | None = None,
    nperseg: int = 1024,
    overlap: float = 0.5,
    window="hann",
    fmin: float | None = None,
    fmax: float | None = None,
) -> FRFEstimate:
    """Estimate FRFs (H1, H2, Hv) and coherence by Welch averaging.

    Either ``records`` (a ``rom.Recording`` or a list of them; ``response``
    picks the y:, v: or a: channels and so the FRF kind) or arrays ``x``
    (n_in, T) or a list of such, ``y`` (n_out, T) likewise, ``dt`` (s),
    ``inputs``/``outputs`` names and ``kind``.  Segments from all records are
    averaged together (several hammer runs, one per reference, give a
    well-conditioned Gxx).  The DC line is dropped; ``fmin``/``fmax`` cut the band.
    """
    if records is not None:
        if x is not None or y is not None:
            raise ValueError("give either records or x/y arrays, not both")
        xs, ys, dt, inputs, outputs, kind_r = _from_recordings(records, inputs, outputs, response)
        kind = kind_r if kind is None else kind
    else:
        if x is None or y is None or dt is None:
            raise ValueError("without records, x (n_in, T), y (n_out, T) and dt (s) are required")
        xs = [np.atleast_2d(np.asarray(v, dtype=float)) for v in (x if isinstance(x, (list, tuple)) else [x])]
        ys = [np.atleast_2d(np.asarray(v, dtype=float)) for v in (y if isinstance(y, (list, tuple)) else [y])]
        if len(xs) != len(ys):
            raise ValueError(f"x and y must hold the same number of records, got {len(xs)} and {len(ys)}")
        inputs = tuple(inputs) if inputs is not None else tuple(f"in{k}" for k in range(xs[0].shape[0]))
        outputs = tuple(outputs) if outputs is not None else tuple(f"out{k}" for k in range(ys[0].shape[0]))
        kind = "receptance" if kind is None else kind
        for k, (xa, ya) in enumerate(zip(xs, ys)):
            if xa.shape[0] != len(inputs) or ya.shape[0] != len(outputs) or xa.shape[1] != ya.shape[1]:
                raise ValueError(
                    f"record {k}: x must be (n_in={len(inputs)}, T) and y (n_out={len(outputs)}, T) with the "
                    f"same T, got {xa.shape} and {ya.shape}"
                )
            if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ya))):
                raise ValueError(f"record {k} contains NaN or inf")
    dt = float(dt)
    if not dt > 0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    nperseg = int(nperseg)
    if nperseg < 4:
        raise ValueError(f"nperseg must be >= 4 samples, got {nperseg}")
    if not 0 <= overlap < 1:
        raise ValueError(f"overlap must be a fraction in [0, 1), got {overlap}")
    step = max(1, int(round(nperseg * (1 - overlap))))
    win = scipy.signal.get_window(window, nperseg)
    n_i, n_o = len(inputs), len(outputs)
    nf = nperseg // 2 + 1
    gxx = np.zeros((nf, n_i, n_i), complex)
    gyx = np.zeros((nf, n_o, n_i), complex)
    gyy = np.zeros((nf, n_o), float)
    n_seg = 0
    for xa, ya in zip(xs, ys):
        g_xx, g_yx, g_yy, n_r = _spectra(xa, ya, nperseg, step, win, 1.0 / dt)
        gxx, gyx, gyy, n_seg = gxx + g_xx, gyx + g_yx, gyy + g_yy, n_seg + n_r
    if n_seg < n_i:
        raise ValueError(f"{n_seg} segment(s) cannot resolve {n_i} inputs; use longer records or smaller nperseg")
    freq = np.fft.rfftfreq(nperseg, dt)
    lo = freq[1] if fmin is None else max(float(fmin), freq[1])
    hi = freq[-1] if fmax is None else float(fmax)
    sel = (freq >= lo) & (freq <= hi)
    if sel.sum() < 2:
        raise ValueError(f"band {lo}..{hi} Hz holds fewer than 2 lines of the {1 / (nperseg * dt):g} Hz grid")
    freq, gxx, gyx, gyy = freq[sel], gxx[sel], gyx[sel], gyy[sel]
    cond = np.linalg.cond(gxx)
    if np.any(~np.isfinite(cond)) or np.max(cond) > 1e12:
        raise ValueError("input cross-spectral matrix Gxx is singular: the inputs are fully correlated "
                         "(or one carries no force); H1 needs independent excitation of every reference")
    gxx_inv = np.linalg.inv(gxx)
    h1 = np.einsum("foi,fij->ojf", gyx, gxx_inv)  # Gyx Gxx^-1
    coh = np.einsum("foi,fij,foj->of", gyx, gxx_inv, gyx.conj()).real / gyy.T
    h2 = None
    if n_i == 1:
        h2 = (gyy / gyx[:, :, 0].conj()).T[:, None, :]  # Gyy / Gxy
    # Hv: per output and line, null vector of [[Gxx, Gxy_o], [Gyx_o, Gyy_o]] -> [h; -1]
    big = np.zeros((freq.size, n_o, n_i + 1, n_i + 1), complex)
    big[:, :, :n_i, :n_i] = gxx[:, None]
    big[:, :, :n_i, n_i] = gyx.conj()
    big[:, :, n_i, :n_i] = gyx
    big[:, :, n_i, n_i] = gyy
    _, vec = np.linalg.eigh(big)
    v = vec[..., 0]  # smallest eigenvalue, (F, n_o, n_i+1)
    hv = (-v[..., :n_i] / v[..., n_i : n_i + 1]).conj()  # v^H [x; y] = 0 -> y = h x
    hv = np.transpose(hv, (1, 2, 0))
    mk = lambda h: FRFData(freq, h, outputs, inputs, kind)  # noqa: E731
    return FRFEstimate(mk(h1), None if h2 is None else mk(h2), mk(hv), coh, n_seg, freq)


def merge_frf(parts) -> FRFData:
    """Join FRF sets measured separately (e.g. one file per reference) into one matrix.

    All parts need the same frequency axis and kind; every (output, input)
    pair must be given exactly once and the union must be a full matrix.
    """
    parts = list(parts)
    if not parts:
        raise ValueError("merge_frf needs at least one FRFData")
    if len(parts) == 1:
        return parts[0]
    ref = parts[0]
    entries = {}
    for k, p in enumerate(parts):
        if not isinstance(p, FRFData):
            raise TypeError(f"parts[{k}] must be a rom.FRFData, got {type(p).__name__}")
        if p.kind != ref.kind:
            raise ValueError(f"parts[{k}] is {p.kind}, parts[0] is {ref.kind}; convert with .to_kind() first")
        if p.freq.shape != ref.freq.shape or np.max(np.abs(p.freq - ref.freq)) > 1e-9 * ref.freq[-1]:
            raise ValueError(f"parts[{k}] has a different frequency axis than parts[0]")
        for o, out in enumerate(p.outputs):
            for i, inp in enumerate(p.inputs):
                if (out, inp) in entries:
                    raise ValueError(f"FRF {out} / {inp} is given more than once (parts[{k}])")
                entries[(out, inp)] = p.frf[o, i]
    outputs = list(dict.fromkeys(o for o, _ in entries))
    inputs = list(dict.fromkeys(i for _, i in entries))
    missing = [(o, i) for o in outputs for i in inputs if (o, i) not in entries]
    if missing:
        raise ValueError(f"merged FRFs do not form a full matrix; missing {len(missing)} pair(s), e.g. {missing[:3]}")
    h = np.stack([np.stack([entries[(o, i)] for i in inputs]) for o in outputs])
    note = "; ".join(dict.fromkeys(p.units_note for p in parts if p.units_note))
    return FRFData(ref.freq, h, tuple(outputs), tuple(inputs), ref.kind, note)
