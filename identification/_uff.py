"""Universal File Format (UFF/UNV) exchange through pyuff.

* :func:`read_uff_frf`   FRFs from dataset 58 (ASCII) or 58b (binary) -> ``rom.FRFData``
* :func:`write_uff_frf`  ``rom.FRFData`` -> dataset 58 / 58b (one dataset per FRF)
* :func:`write_uff_modes` identified real modes -> dataset 55 (one per mode)

DOF names map to UFF as ``"<entity>:<axis>"``: the entity name (max 10
characters) goes to the response/reference entity-name fields, each distinct
entity gets a node number, the axis (x, y, z, rx, ry, rz) the direction code
1..6.  On reading, a DOF is named ``"<entity>:<axis>"`` when every entity name
belongs to one node, else ``"n<node>:<axis>"``; negative direction codes flip
the sign so that names always refer to the + axis.  The FRF kind comes from the
ordinate's specific data type (8 displacement -> receptance, 11 velocity ->
mobility, 12 acceleration -> accelerance) over force (13).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from rom import FRFData
from rom._files import atomic_write_bytes, check_writable

AXES = ("x", "y", "z", "rx", "ry", "rz")
_KIND_OF_TYPE = {8: "receptance", 11: "mobility", 12: "accelerance"}
_TYPE_OF_KIND = {v: k for k, v in _KIND_OF_TYPE.items()}


def _split(name: str):
    ent, sep, axis = name.rpartition(":")
    if not sep or axis not in AXES or not ent:
        raise ValueError(f"DOF name {name!r} cannot be written to UFF: expected '<entity>:<axis>' with axis in {AXES}")
    if len(ent) > 10 or " " in ent:
        raise ValueError(f"DOF name {name!r}: UFF entity names hold at most 10 characters without spaces")
    return ent, AXES.index(axis) + 1


def _node_map(names):
    nodes = {}
    for n in names:
        ent, _ = _split(n)
        nodes.setdefault(ent, len(nodes) + 1)
    return nodes


def _write_sets(path, sets, overwrite):
    import pyuff

    path = check_writable(path, overwrite)
    # pyuff writes by file name; write to a scratch file, then move into place atomically
    fd, tmp = tempfile.mkstemp(suffix=path.suffix or ".uff")
    os.close(fd)
    os.unlink(tmp)
    try:
        uff = pyuff.UFF(tmp)
        uff.write_sets(sets, mode="add")  # "overwrite" truncates binary 58b headers (pyuff 2.5); tmp is fresh
        data = Path(tmp).read_bytes()
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return atomic_write_bytes(path, data, overwrite)


def write_uff_frf(path, frf: FRFData, overwrite: bool = False, binary: bool = False, comment: str = "") -> Path:
    """Write every FRF of ``frf`` as a dataset 58 (``binary=True``: 58b)."""
    import pyuff

    nodes = _node_map(frf.outputs + frf.inputs)
    df = float(frf.freq[1] - frf.freq[0])
    sets = []
    for o, out in enumerate(frf.outputs):
        ent_o, dir_o = _split(out)
        for i, inp in enumerate(frf.inputs):
            ent_i, dir_i = _split(inp)
            sets.append(pyuff.prepare_58(
                binary=int(bool(binary)), id1=f"FRF {out} / {inp}", id2=comment[:80] or "NONE", id3="NONE",
                id4="NONE", id5="NONE", func_type=4, ver_num=0, load_case_id=0,
                rsp_ent_name=ent_o, rsp_node=nodes[ent_o], rsp_dir=dir_o,
                ref_ent_name=ent_i, ref_node=nodes[ent_i], ref_dir=dir_i,
                ord_data_type=6, num_pts=frf.freq.size, abscissa_spacing=1,
                abscissa_min=float(frf.freq[0]), abscissa_inc=df,
                abscissa_spec_data_type=18, ordinate_spec_data_type=_TYPE_OF_KIND[frf.kind],
                orddenom_spec_data_type=13, data=frf.frf[o, i].astype(complex), x=frf.freq.astype(float),
            ))
    return _write_sets(path, sets, overwrite)


def read_uff_frf(path, kind: str | None = None) -> FRFData:
    """Read all FRF datasets 58/58b of a UFF file into one ``rom.FRFData``.

    Every (response, reference) pair must appear once and all FRFs must share
    one uniform frequency axis.  ``kind`` overrides (or supplies, when the
    file's ordinate type is not 8/11/12) the FRF kind.
    """
    import pyuff

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such UFF file")
    try:
        uff = pyuff.UFF(str(path))
        types = np.asarray(uff.get_set_types()).astype(int)
    except Exception as exc:  # pyuff raises bare Exceptions on malformed files
        raise ValueError(f"{path}: cannot parse as UFF ({exc})") from None
    idx = np.flatnonzero(types == 58)
    if idx.size == 0:
        raise ValueError(f"{path}: no dataset 58 (FRF) in the file; found dataset types {sorted(set(types.tolist()))}")
    sets = uff.read_sets(list(idx))
    if isinstance(sets, dict):
        sets = [sets]
    sets = [s for s in sets if int(s.get("func_type", 4)) == 4]
    if not sets:
        raise ValueError(f"{path}: datasets 58 hold no frequency response functions (function type 4)")

    def ent_name(s, which):
        e = str(s.get(f"{which}_ent_name", "")).strip()
        return "" if e.upper() in ("", "NONE") else e

    # entity -> node uniqueness decides the naming
    ent_nodes: dict = {}
    for s in sets:
        for w in ("rsp", "ref"):
            ent_nodes.setdefault(ent_name(s, w), set()).add(int(s[f"{w}_node"]))
    use_ent = all(e and len(v) == 1 for e, v in ent_nodes.items())

    def dof(s, which):
        d = int(s[f"{which}_dir"])
        if abs(d) not in range(1, 7):
            raise ValueError(f"{path}: {which} direction code {d} is not one of +-1..6")
        base = ent_name(s, which) if use_ent else f"n{int(s[f'{which}_node'])}"
        return f"{base}:{AXES[abs(d) - 1]}", np.sign(d)

    x0 = np.asarray(sets[0]["x"], dtype=float)
    kinds = set()
    entries = {}
    for s in sets:
        x = np.asarray(s["x"], dtype=float)
        if x.shape != x0.shape or np.max(np.abs(x - x0)) > 1e-9 * max(1.0, np.max(np.abs(x0))):
            raise ValueError(f"{path}: FRFs have different frequency axes; resample to one axis first")
        (out, so), (inp, si) = dof(s, "rsp"), dof(s, "ref")
        if (out, inp) in entries:
            raise ValueError(f"{path}: FRF {out} / {inp} appears more than once")
        entries[(out, inp)] = np.asarray(s["data"], dtype=complex) * so * si
        kinds.add(_KIND_OF_TYPE.get(int(s.get("ordinate_spec_data_type", 0))))
    if kind is None:
        if len(kinds) != 1 or None in kinds:
            raise ValueError(
                f"{path}: cannot tell the FRF kind from the ordinate data types ({sorted(map(str, kinds))}); "
                "pass kind='receptance' | 'mobility' | 'accelerance'"
            )
        kind = kinds.pop()
    outputs = list(dict.fromkeys(k[0] for k in entries))
    inputs = list(dict.fromkeys(k[1] for k in entries))
    missing = [(o, i) for o in outputs for i in inputs if (o, i) not in entries]
    if missing:
        raise ValueError(f"{path}: incomplete FRF matrix, missing {len(missing)} pair(s) e.g. {missing[:3]}")
    h = np.stack([np.stack([entries[(o, i)] for i in inputs]) for o in outputs])
    return FRFData(x0, h, tuple(outputs), tuple(inputs), kind)


def write_uff_modes(path, result, overwrite: bool = False) -> Path:
    """Write the real mode shapes of a ``ModalResult`` (or a ``rom.ModalROM``) as datasets 55.

    Normal-mode data (analysis type 2); modal mass 1 when the shapes are
    mass-normalised (0 = unknown otherwise), viscous damping ratio, frequency in Hz.
    """
    import pyuff

    model = getattr(result, "model", result)
    phi = np.asarray(model.phi, dtype=float)
    f_hz = np.asarray(model.omega, dtype=float) / (2 * np.pi)
    zeta = np.asarray(model.zeta, dtype=float)
    massn = bool(getattr(result, "mass_normalised", model.meta.get("mass_normalised", True)))
    nodes = _node_map(model.dofs)
    rot = any(_split(d)[1] > 3 for d in model.dofs)
    n_comp = 6 if rot else 3
    node_nums = np.array(list(nodes.values()), dtype=int)
    sets = []
    for r in range(phi.shape[1]):
        comp = np.zeros((n_comp, len(nodes)))
        for k, d in enumerate(model.dofs):
            ent, direc = _split(d)
            comp[direc - 1, nodes[ent] - 1] = phi[k, r]
        kw = {f"r{j + 1}": comp[j] for j in range(n_comp)}
        sets.append(pyuff.prepare_55(
            model_type=1, id1=f"mode {r + 1} identified (pLSCF + LSFD)", id2="NONE", id3="NONE", id4="NONE",
            id5="NONE", analysis_type=2, data_ch=3 if rot else 2, spec_data_type=8, data_type=2,
            n_data_per_node=n_comp, node_nums=node_nums, load_case=1, mode_n=r + 1,
            modal_m=1.0 if massn else 0.0, freq=float(f_hz[r]), modal_damp_vis=float(zeta[r]),
            modal_damp_his=0.0, **kw,
        ))
    return _write_sets(path, sets, overwrite)
