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


# ----------------------------------------------------------------------------- verdicts
def _gamma_and_jacobian_np(model: ModalROM, q):
    """(gamma(q), d gamma/dq) in numpy for one q (l,): the path checks call it per Newton step, where
    dispatching JAX operations one by one costs far more than the arithmetic."""
    from . import _polynomial as poly

    l = q.size
    gam, jac = np.zeros(l), np.zeros((l, l))
    for deg, coef in ((2, model.quadratic), (3, model.cubic)):
        if coef is None:
            continue
        coef = np.asarray(coef, dtype=float)
        idx = poly.monomial_indices(l, deg)
        factors = q[idx]  # (n, deg)
        gam += coef @ np.prod(factors, axis=1)
        dmono = np.zeros((idx.shape[0], l))
        for c in range(deg):
            others = np.prod(np.delete(factors, c, axis=1), axis=1)
            np.add.at(dmono, (np.arange(idx.shape[0]), idx[:, c]), others)
        jac += coef @ dmono
    return gam, jac


def _tangent_ratio(model: ModalROM, q) -> float:
    """Smallest eigenvalue of the scaled tangent Omega^-1 (Omega^2 + d gamma/dq) Omega^-1 at q."""
    w = np.asarray(model.omega, dtype=float)
    k = np.diag(w**2) + _gamma_and_jacobian_np(model, np.asarray(q, dtype=float))[1]
    k = k / np.outer(w, w)
    return float(np.linalg.eigvalsh(0.5 * (k + k.T))[0])


def equilibrium_along_path(model: ModalROM, forces, substeps: int = 4, max_iterations: int = 40,
                           rtol: float = 1e-10) -> dict:
    """Static equilibria omega^2 q + gamma(q) = phi^T f along a load path ``forces`` (k, n_dof), N, followed
    in order from the unloaded state (Newton, each load warm-started from the last, ``substeps`` increments
    between rows).

    Returns {"exists": every load has a converged equilibrium on the branch from zero with a positive-
    definite tangent, "fraction_reached": share of the path's loads solved before the first failure,
    "first_failure": index of that load or None, "reason", "min_tangent_ratio": least scaled tangent
    eigenvalue met (1 for a linear ROM; <= 0 means a limit point or an unstable branch), "q_end": the
    last equilibrium}.  A failed Newton solve (a limit point: the load exceeds what the branch carries)
    is reported, not hidden.
    """
    f = np.atleast_2d(np.asarray(forces, dtype=float))
    if f.shape[-1] != model.n_dofs:
        raise ValueError(f"forces must have shape (k, {model.n_dofs}) (one column per model DOF), got {f.shape}")
    w2 = np.asarray(model.omega, dtype=float) ** 2
    phi = np.asarray(model.phi, dtype=float)
    q = np.zeros(model.n_modes)
    p_prev = np.zeros(model.n_modes)
    lam_min = 1.0
    for i, fi in enumerate(f):
        p_i = fi @ phi
        for s in range(1, substeps + 1):
            p = p_prev + (p_i - p_prev) * s / substeps
            scale = np.max(np.abs(p)) + np.max(w2 * np.abs(q)) + 1e-300
            ok = False
            for _ in range(max_iterations):
                gam, dgam = _gamma_and_jacobian_np(model, q)
                r = w2 * q - p + gam
                if np.max(np.abs(r)) <= rtol * scale:
                    ok = True
                    break
                jac = np.diag(w2) + dgam
                try:
                    dq = np.linalg.solve(jac, -r)
                except np.linalg.LinAlgError:
                    break
                q = q + dq
                if not np.all(np.isfinite(q)):
                    break
            if not ok:
                return {"exists": False, "fraction_reached": i / len(f), "first_failure": i,
                        "reason": "Newton did not converge: the load passes a limit point of the branch from zero",
                        "min_tangent_ratio": lam_min, "q_end": q.tolist() if np.all(np.isfinite(q)) else None}
            lam_min = min(lam_min, _tangent_ratio(model, q))
            if lam_min <= 0:
                return {"exists": False, "fraction_reached": i / len(f), "first_failure": i,
                        "reason": "the tangent stiffness lost positive definiteness (limit point / unstable branch)",
                        "min_tangent_ratio": lam_min, "q_end": q.tolist()}
        p_prev = p_i
    return {"exists": True, "fraction_reached": 1.0, "first_failure": None, "reason": "",
            "min_tangent_ratio": lam_min, "q_end": q.tolist()}


def _side_ratio(extreme: float, lo: float, hi: float) -> float:
    """|extreme| relative to the identified bound on its own side (inf when that side was never tested)."""
    bound = hi if extreme >= 0 else lo
    size = max(abs(lo), abs(hi), 1e-300)
    if abs(bound) <= 1e-9 * size:
        return 0.0 if abs(extreme) <= 1e-9 * size else float("inf")
    return float(abs(extreme) / abs(bound))


def validity_verdict(model: ModalROM, q, forces=None, load_path=None, margin: float = 0.05) -> dict:
    """How far a run of ``model`` goes beyond what identified it, and whether its loads have an equilibrium.

    ``q``: modal history (T, l); ``forces``: load history (T, n_dof), N (optional); ``load_path``: static
    loads (k, n_dof) to follow from zero with :func:`equilibrium_along_path` (optional; e.g. the run's
    largest load).  Compared with ``meta["validity"]`` (the tested range) and ``meta["admissible"]``
    (the range where :func:`identification.fit_static_admissible` proved the tangent positive definite).

    Returns a JSON-able dict: ``modal_amplitude_ratio`` per mode (largest |q_r| over the identified bound
    on the same side; inf when the run goes to a side the test never loaded), ``max_modal_amplitude_ratio``
    over the modes that carry nonlinear terms (all modes for a linear ROM), ``load_ratio`` per loaded DOF
    likewise, ``inside_admissible_range`` (None without a record), ``equilibrium`` (the path check or
    None), and ``verdict``: "inside" (within the tested range, + ``margin``), "extrapolated" (beyond it but
    with an equilibrium on the path and, where recorded, inside the admissible range), or "invalid" (no
    equilibrium along the path, or outside the admissible range), with ``messages``.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if q.shape[-1] != model.n_modes:
        raise ValueError(f"q must have shape (T, {model.n_modes}), got {q.shape}")
    validity = model.meta.get("validity") or {}
    admissible = model.meta.get("admissible") or {}
    finite = q[np.all(np.isfinite(q), axis=1)]
    msgs = []
    if finite.shape[0] < q.shape[0]:
        msgs.append("the modal history contains NaN or inf (the run failed)")
    nonlinear = set()
    if not model.is_linear:
        from . import _polynomial as poly

        for deg, coef in ((2, model.quadratic), (3, model.cubic)):
            if coef is None:
                continue
            c = np.abs(np.asarray(coef))
            mono = poly.monomial_indices(model.n_modes, deg)
            for r, n in zip(*np.nonzero(c > 0)):
                nonlinear.add(int(r))
                nonlinear.update(int(i) for i in mono[n])
    ratios = {}
    if "q_min" in validity and finite.size:
        for r in range(model.n_modes):
            col = finite[:, r]
            ext = float(col[np.argmax(np.abs(col))])
            ratios[r] = _side_ratio(ext, validity["q_min"][r], validity["q_max"][r])
    judged = sorted(nonlinear) if nonlinear else list(ratios)
    max_q = max((ratios[r] for r in judged if r in ratios), default=None)
    load_ratio = {}
    if forces is not None and "load_min" in validity:
        f = np.atleast_2d(np.asarray(forces, dtype=float))
        for d in validity["load_min"]:
            if d in model.dofs:
                col = f[:, model.dof_index(d)]
                col = col[np.isfinite(col)]
                if col.size:
                    ext = float(col[np.argmax(np.abs(col))])
                    load_ratio[d] = _side_ratio(ext, validity["load_min"][d], validity["load_max"][d])
    inside_adm = None
    if admissible.get("box_scaled_modal") and finite.size:
        kept = admissible.get("modes", [])
        box = np.asarray(admissible["box_scaled_modal"], dtype=float)
        inside_adm = bool(np.all(np.abs(finite[:, kept]) <= box[None, :] * (1 + 1e-9)))
    eq = equilibrium_along_path(model, load_path) if load_path is not None else None
    if eq is not None and not eq["exists"]:
        verdict = "invalid"
        msgs.append(
            f"no static equilibrium along the load path: {eq['reason']} (at {100 * eq['fraction_reached']:.0f} % "
            "of the path)"
        )
    elif inside_adm is False:
        verdict = "invalid"
        msgs.append("the run leaves the range where the tangent stiffness was shown positive definite "
                    f"({admissible.get('summary', 'meta[admissible]')})")
    elif finite.shape[0] < q.shape[0]:
        verdict = "invalid"
    elif (max_q is not None and max_q > 1 + margin) or any(v > 1 + margin for v in load_ratio.values()):
        verdict = "extrapolated"
        every = [max_q or 0.0] + list(load_ratio.values())
        worst = max(every)
        if np.isfinite(worst):
            msgs.append(f"the run reaches {worst:.3g}x the identified range")
        else:
            tested = max((v for v in every if np.isfinite(v)), default=0.0)
            msgs.append("the run goes to a side of zero the test never loaded (on the tested sides it reaches "
                        f"{tested:.3g}x the identified range)")
    else:
        verdict = "inside"
    as_json = lambda v: None if v is None else (float(v) if np.isfinite(v) else "inf")  # noqa: E731
    return {
        "verdict": verdict,
        "usable": verdict != "invalid",
        "source": validity.get("source"),
        "modal_amplitude_ratio": {f"q{r + 1}": as_json(v) for r, v in ratios.items()},
        "max_modal_amplitude_ratio": as_json(max_q),
        "load_ratio": {d: as_json(v) for d, v in load_ratio.items()},
        "inside_admissible_range": inside_adm,
        "equilibrium": eq,
        "messages": msgs,
    }


def drop_validity(model: ModalROM, result, attitude_deg: float = 0.0, n_path: int = 21) -> dict:
    """:func:`validity_verdict` of one (unbatched) drop of ``model`` (a ``rom.DropResult``): its modal history,
    the tire force as the load on the wheel (along the global vertical, i.e. cos(a) e_z + sin(a) e_x in gear
    axes at attitude a), and the static load path from zero to the peak tire force."""
    if "wheel:z" not in model.dofs:
        raise ValueError(f"drop_validity needs the DOF 'wheel:z' in the model, got {list(model.dofs)}")
    th = np.deg2rad(float(attitude_deg))
    direction = np.zeros(model.n_dofs)
    direction[model.dof_index("wheel:z")] = np.cos(th)
    if "wheel:x" in model.dofs:
        direction[model.dof_index("wheel:x")] = np.sin(th)
    fn = np.asarray(result.tire_normal_force, dtype=float).ravel()
    peak = float(np.max(fn[np.isfinite(fn)])) if np.any(np.isfinite(fn)) else float("nan")
    path = None
    if np.isfinite(peak):
        path = np.linspace(0.0, 1.0, n_path)[1:, None] * peak * direction[None, :]
    out = validity_verdict(model, np.asarray(result.q), forces=fn[:, None] * direction[None, :], load_path=path)
    out["peak_tire_force_n"] = peak
    return out
