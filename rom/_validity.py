"""Range of validity of an identified ROM.

A polynomial modal stiffness fitted to a static test is trustworthy only over
the range that test covered.  The identification records that range in
``model.meta["validity"]``::

    {"source": str, "q_min": [l], "q_max": [l], "y_min": {dof: m}, "y_max": {dof: m},
     "load_min": {dof: N}, "load_max": {dof: N}}

and :func:`check_validity` compares a later simulation against it.
"""

from __future__ import annotations

import warnings
from typing import Optional

import numpy as np

from ._model import ModalROM


def validity_range(model: ModalROM, q, forces=None, label: str = "static test") -> dict:
    """The range covered by modal coordinates ``q`` (n, l) (and forces (n, n_dof), N): a JSON-able dict.

    The unloaded state (q = 0) is always inside the range.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if q.shape[-1] != model.n_modes:
        raise ValueError(f"q must have shape (n, {model.n_modes}), got {q.shape}")
    zero = np.zeros((1, model.n_modes))
    qz = np.vstack([zero, q])
    y = qz @ np.asarray(model.phi, dtype=float).T
    out = {
        "source": label,
        "q_min": qz.min(0).tolist(),
        "q_max": qz.max(0).tolist(),
        "y_min": {d: float(y[:, i].min()) for i, d in enumerate(model.dofs)},
        "y_max": {d: float(y[:, i].max()) for i, d in enumerate(model.dofs)},
    }
    if forces is not None:
        f = np.vstack([np.zeros((1, model.n_dofs)), np.atleast_2d(np.asarray(forces, dtype=float))])
        if f.shape[-1] != model.n_dofs:
            raise ValueError(f"forces must have shape (n, {model.n_dofs}), got {f.shape[1:]}")
        loaded = np.any(f != 0, axis=0)
        out["load_min"] = {d: float(f[:, i].min()) for i, d in enumerate(model.dofs) if loaded[i]}
        out["load_max"] = {d: float(f[:, i].max()) for i, d in enumerate(model.dofs) if loaded[i]}
    return out


def _outside(name, values, lo, hi, margin, unit):
    """One message if ``values`` leave [lo, hi] by more than ``margin`` times the range's size."""
    v_min, v_max = float(np.min(values)), float(np.max(values))
    size = max(abs(lo), abs(hi), hi - lo)
    if size <= 0:
        return None
    over = v_max - hi
    under = lo - v_min
    worst = max(over, under)
    if worst <= margin * size:
        return None
    side, value, bound = ("above", v_max, hi) if over >= under else ("below", v_min, lo)
    u = f" {unit}" if unit else ""
    return (f"{name} reaches {value:.4g}{u}, {worst:.3g}{u} {side} the identified range "
            f"[{lo:.4g}, {hi:.4g}]{u} ({100 * worst / size:.0f} % of its size)")


def check_validity(model: ModalROM, history, kind: str = "auto", margin: float = 0.05,
                   forces=None, emit: bool = False) -> list[str]:
    """Warnings (one string per quantity) where ``history`` leaves the model's identified range.

    ``history``: modal coordinates q (T, l), displacements y (T, n_dof), or a
    ``rom.Response`` (its ``q`` is used).  ``kind``: "q", "y" or "auto"
    (by the last axis; required when n_modes == n_dofs).  ``margin``: tolerated
    excursion as a fraction of each range's size.  ``forces`` (T, n_dof), N:
    optionally checked against the tested loads.  Returns [] when the model
    records no ``meta["validity"]`` (nothing to compare; one message says so
    only if ``emit``).  ``emit`` also issues each message as a
    ``UserWarning``.
    """
    validity = model.meta.get("validity")
    if hasattr(history, "q") and hasattr(history, "y"):
        history, kind = history.q, "q"
    x = np.asarray(history, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2:
        raise ValueError(f"history must be (T, n_modes) modal coordinates or (T, n_dofs) displacements, got {x.shape}")
    if kind == "auto":
        if x.shape[1] == model.n_modes and x.shape[1] != model.n_dofs:
            kind = "q"
        elif x.shape[1] == model.n_dofs and x.shape[1] != model.n_modes:
            kind = "y"
        elif x.shape[1] == model.n_modes:
            raise ValueError("history is ambiguous (n_modes == n_dofs); pass kind='q' or kind='y'")
        else:
            raise ValueError(f"history has {x.shape[1]} columns; expected {model.n_modes} (q) or {model.n_dofs} (y)")
    if kind not in ("q", "y"):
        raise ValueError(f"kind must be 'auto', 'q' or 'y', got {kind!r}")
    if (kind == "q" and x.shape[1] != model.n_modes) or (kind == "y" and x.shape[1] != model.n_dofs):
        raise ValueError(f"history has {x.shape[1]} columns, which does not match kind={kind!r}")
    if not np.all(np.isfinite(x)):
        msgs = ["history contains NaN or inf: the simulation failed, far outside any identified range"]
    else:
        msgs = []
    if not validity:
        if emit:
            warnings.warn("model records no identified range (meta['validity']); nothing checked", UserWarning,
                          stacklevel=2)
        return []
    src = validity.get("source", "static test")
    finite = x[np.all(np.isfinite(x), axis=1)]
    if finite.size:
        if kind == "q":
            for r in range(model.n_modes):
                m = _outside(f"modal coordinate q{r + 1}", finite[:, r], validity["q_min"][r], validity["q_max"][r],
                             margin, "")
                if m:
                    msgs.append(m)
            y = finite @ np.asarray(model.phi, dtype=float).T
        else:
            y = finite
        for i, d in enumerate(model.dofs):
            if d in validity.get("y_min", {}):
                m = _outside(f"displacement {d}", y[:, i] * 1e3, 1e3 * validity["y_min"][d],
                             1e3 * validity["y_max"][d], margin, "mm")
                if m:
                    msgs.append(m)
    if forces is not None and "load_min" in validity:
        f = np.atleast_2d(np.asarray(forces, dtype=float))
        if f.shape[-1] != model.n_dofs:
            raise ValueError(f"forces must have shape (T, {model.n_dofs}), got {f.shape}")
        for i, d in enumerate(model.dofs):
            if d in validity["load_min"]:
                m = _outside(f"load {d}", f[:, i], validity["load_min"][d], validity["load_max"][d], margin, "N")
                if m:
                    msgs.append(m)
    msgs = [f"{m} (identified from {src})" for m in msgs]
    if emit:
        for m in msgs:
            warnings.warn(m, UserWarning, stacklevel=2)
    return msgs
