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

Units (see :mod:`identification._uff_units`): each axis is converted to SI
from its units label, else from the file's dataset 164 unit system and the
axis' specific data type (or, for a general type, its unit exponents); the
conversion is stated in ``FRFData.units_note`` / the recording's comments.
Files written here carry a dataset 164 (SI) and SI units labels.

* :func:`read_uff_recording`  time histories (dataset 58, function type 1) -> ``rom.Recording``
* :func:`write_uff_recording` ``rom.Recording`` -> datasets 58 (function type 1)
* :func:`read_recording_any`  a recording by suffix: ``.uff`` / ``.unv`` here, else ``rom.read_recording`` (CSV)
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import cast

import numpy as np

from rom import FRFData, Recording
from rom._files import atomic_write_bytes, check_writable

from ._uff_units import TYPE_DIMS, axis_unit, frf_unit, parse_unit, si_name, unit_system

AXES = ("x", "y", "z", "rx", "ry", "rz")
_KIND_OF_TYPE = {8: "receptance", 11: "mobility", 12: "accelerance"}
_TYPE_OF_KIND = {v: k for k, v in _KIND_OF_TYPE.items()}
_KIND_DIMS = {"receptance": (1, -1, 0), "mobility": (1, -1, -1), "accelerance": (1, -1, -2)}  # (m, N, s)
_SI_LABEL = {8: "m", 11: "m/s", 12: "m/s^2", 13: "N", 17: "s", 18: "Hz"}
# recording channel group <-> ordinate specific data type of a time history
_TYPE_OF_GROUP = {"y": 8, "v": 11, "a": 12, "u": 13}
_GROUP_OF_TYPE = {8: "y", 11: "v", 12: "a", 13: "u", 9: "u"}


def _si_164():
    import pyuff

    return pyuff.prepare_164(units_code=1, units_description="SI", temp_mode=1, length=1.0, force=1.0, temp=1.0,
                             temp_offset=273.15)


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


def _open(path):
    """All datasets of a UFF file as dicts, the unit system of its (first) dataset 164, and the type list."""
    import pyuff

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such UFF file")
    try:
        uff = pyuff.UFF(str(path))
        types = np.asarray(uff.get_set_types()).astype(int)
    except Exception as exc:  # pyuff raises bare Exceptions on malformed files
        raise ValueError(f"{path}: cannot parse as UFF ({exc})") from None
    i164 = np.flatnonzero(types == 164)
    try:
        # pyuff is unannotated: read_sets of one index returns that set's dict
        system = unit_system(cast(dict, uff.read_sets(int(i164[0]))) if i164.size else None)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    if i164.size > 1:
        raise ValueError(f"{path}: {i164.size} datasets 164 (units); a file must state one unit system")
    return uff, types, system


def _read_58(path, uff, types, func_type, what):
    idx = np.flatnonzero(types == 58)
    if idx.size == 0:
        raise ValueError(
            f"{path}: no dataset 58 ({what}) in the file; found dataset types {sorted(set(types.tolist()))}"
        )
    sets = uff.read_sets(list(idx))
    if isinstance(sets, dict):
        sets = [sets]
    sets = [s for s in sets if int(s.get("func_type", 4)) == func_type]
    if not sets:
        raise ValueError(f"{path}: datasets 58 hold no {what} (function type {func_type})")
    return sets


def _ent_name(s, which):
    e = str(s.get(f"{which}_ent_name", "")).strip()
    return "" if e.upper() in ("", "NONE") else e


def _dof_namer(path, sets, whiches):
    """``dof(s, which) -> (name, sign)``: entity names when each belongs to one node, else node numbers."""
    ent_nodes: dict = {}
    for s in sets:
        for w in whiches:
            ent_nodes.setdefault(_ent_name(s, w), set()).add(int(s[f"{w}_node"]))
    use_ent = all(e and len(v) == 1 for e, v in ent_nodes.items())

    def dof(s, which):
        d = int(s[f"{which}_dir"])
        if abs(d) not in range(1, 7):
            raise ValueError(f"{path}: {which} direction code {d} is not one of +-1..6")
        base = _ent_name(s, which) if use_ent else f"n{int(s[f'{which}_node'])}"
        return f"{base}:{AXES[abs(d) - 1]}", np.sign(d)

    return dof


def _abscissa(path, s, system, code, name):
    """The dataset's abscissa in SI; checks that it is ``name`` (type ``code``) when the type is stated."""
    stated = int(s.get("abscissa_spec_data_type", 0))
    if stated not in (0, 1, code):
        raise ValueError(f"{path}: abscissa data type {stated} is not {name} ({code})")
    where = f"{path} ({s.get('id1', '').strip() or 'dataset 58'})"
    if stated == 0:
        s = {**s, "abscissa_spec_data_type": code}
    unit, note = axis_unit(s, "abscissa", system, where)
    if unit.dims not in ((0, 0, 0), TYPE_DIMS[code]):
        raise ValueError(f"{where}: abscissa unit {si_name(unit.dims)} is not a {name}")
    return np.asarray(s["x"], dtype=float) * unit.factor, note


def _ordinate_label(unit: str | None, si: str, dims):
    """(file label, SI->file factor) of an ordinate written in ``unit`` (None: SI)."""
    if unit is None:
        return si, 1.0
    u = parse_unit(unit)
    if u.dims != tuple(dims):
        raise ValueError(f"unit {unit!r} ({si_name(u.dims)}) does not fit {si} ({si_name(dims)})")
    return unit, 1.0 / u.factor


def write_uff_frf(path, frf: FRFData, overwrite: bool = False, binary: bool = False, comment: str = "",
                  unit: str | None = None) -> Path:
    """Write every FRF of ``frf`` as a dataset 58 (``binary=True``: 58b), after a dataset 164 (SI).

    ``unit`` writes the ordinate in another unit of the same dimension, e.g.
    ``"g/N"`` or ``"mm/s^2/N"`` for an accelerance (default: SI, ``m/s^2/N``);
    it is stated in the ordinate units label, which readers honour.
    """
    import pyuff

    nodes = _node_map(frf.outputs + frf.inputs)
    df = float(frf.freq[1] - frf.freq[0])
    num = _SI_LABEL[_TYPE_OF_KIND[frf.kind]]
    label, scale = _ordinate_label(unit, f"{num}/N", _KIND_DIMS[frf.kind])
    num_label, den_label = (num, "N") if unit is None else (label, "NONE")
    sets = [_si_164()]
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
                abscissa_spec_data_type=18, abscissa_axis_units_lab="Hz",
                ordinate_spec_data_type=_TYPE_OF_KIND[frf.kind], ordinate_axis_units_lab=num_label,
                orddenom_spec_data_type=13, orddenom_axis_units_lab=den_label,
                data=(frf.frf[o, i] * scale).astype(complex), x=frf.freq.astype(float),
            ))
    return _write_sets(path, sets, overwrite)


def read_uff_frf(path, kind: str | None = None) -> FRFData:
    """Read all FRF datasets 58/58b of a UFF file into one ``rom.FRFData`` in SI units.

    Every (response, reference) pair must appear once and all FRFs must share
    one uniform frequency axis.  ``kind`` overrides (or supplies, when the
    file's ordinate type is not 8/11/12) the FRF kind.  Values in other units
    (labels such as ``g``, ``mm``, ``in``, ``lbf``, or a dataset 164 unit
    system) are converted to SI; ``units_note`` of the result says how.
    """
    path = Path(path)
    uff, types, system = _open(path)
    sets = _read_58(path, uff, types, 4, "frequency response functions")
    dof = _dof_namer(path, sets, ("rsp", "ref"))

    x0, x_note = _abscissa(path, sets[0], system, 18, "frequency")
    kinds, notes = set(), {}
    entries = {}
    for s in sets:
        x, _ = _abscissa(path, s, system, 18, "frequency")
        if x.shape != x0.shape or np.max(np.abs(x - x0)) > 1e-9 * max(1.0, np.max(np.abs(x0))):
            raise ValueError(f"{path}: FRFs have different frequency axes; resample to one axis first")
        (out, so), (inp, si) = dof(s, "rsp"), dof(s, "ref")
        if (out, inp) in entries:
            raise ValueError(f"{path}: FRF {out} / {inp} appears more than once")
        factor, dims, note = frf_unit(s, system, f"{path} (FRF {out} / {inp})")
        entries[(out, inp)] = (np.asarray(s["data"], dtype=complex) * (factor * so * si), dims)
        notes.setdefault(note, []).append(f"{out} / {inp}")
        kinds.add(_KIND_OF_TYPE.get(int(s.get("ordinate_spec_data_type", 0))))
    if kind is None:
        if len(kinds) != 1 or None in kinds:
            raise ValueError(
                f"{path}: cannot tell the FRF kind from the ordinate data types ({sorted(map(str, kinds))}); "
                "pass kind='receptance' | 'mobility' | 'accelerance'"
            )
        kind = kinds.pop()
    assert kind is not None  # None in kinds raised above
    for (out, inp), (_, dims) in entries.items():
        if dims != (0, 0, 0) and dims[:2] != _KIND_DIMS[kind][:2]:  # unknown type: taken as SI (dims 0)
            raise ValueError(
                f"{path}: FRF {out} / {inp} has unit {si_name(dims)}, not a {kind} ({si_name(_KIND_DIMS[kind])})"
            )
    outputs = list(dict.fromkeys(k[0] for k in entries))
    inputs = list(dict.fromkeys(k[1] for k in entries))
    missing = [(o, i) for o in outputs for i in inputs if (o, i) not in entries]
    if missing:
        raise ValueError(f"{path}: incomplete FRF matrix, missing {len(missing)} pair(s) e.g. {missing[:3]}")
    h = np.stack([np.stack([entries[(o, i)][0] for i in inputs]) for o in outputs])
    return FRFData(x0, h, tuple(outputs), tuple(inputs), kind, _units_note(path, system, x_note, notes, len(sets)))


def _units_note(path, system, x_note, notes, n):
    """One line saying how the file's values became SI."""
    head = f"{Path(path).name}: units from " + (f"dataset 164 '{system.name}'" if not system.is_si else "labels / SI")
    parts = [f"abscissa {x_note}"]
    for note, which in notes.items():
        parts.append(
            note
            if len(notes) == 1
            else f"{note} [{len(which)} of {n}: {', '.join(which[:3])}{' ...' if len(which) > 3 else ''}]"
        )
    return f"{head}; " + "; ".join(parts)


def read_uff_recording(path) -> Recording:
    """Read time histories (datasets 58, function type 1) as a ``rom.Recording`` in SI units.

    The ordinate's specific data type names the channel: 13 (excitation force)
    or 9 (reaction force) -> ``u:<dof>``, 8 displacement -> ``y:``, 11 velocity
    -> ``v:``, 12 acceleration -> ``a:``; the DOF is the response node and
    direction, named as for FRFs.  All channels must share one time axis.
    Units are converted as for :func:`read_uff_frf`; the recording's
    ``comments`` hold the ID lines 2 of the datasets and the conversion.
    UFF stores an even abscissa's start and step with 6 significant digits
    (Record 7, E13.5), so the time step is read to that precision.
    """
    path = Path(path)
    uff, types, system = _open(path)
    sets = _read_58(path, uff, types, 1, "time histories")
    dof = _dof_namer(path, sets, ("rsp",))
    t0, t_note = _abscissa(path, sets[0], system, 17, "time")
    groups = {"u": {}, "y": {}, "v": {}, "a": {}}
    notes, comments = {}, []
    for s in sets:
        t, _ = _abscissa(path, s, system, 17, "time")
        if t.shape != t0.shape or np.max(np.abs(t - t0)) > 1e-9 * max(1.0, np.max(np.abs(t0))):
            raise ValueError(f"{path}: time histories have different time axes; resample to one axis first")
        code = int(s.get("ordinate_spec_data_type", 0))
        if code not in _GROUP_OF_TYPE:
            raise ValueError(f"{path}: time history '{s.get('id1', '').strip()}' has ordinate data type {code}; "
                             "expected 8 (displacement), 11 (velocity), 12 (acceleration), 13 or 9 (force)")
        name, sign = dof(s, "rsp")
        group = _GROUP_OF_TYPE[code]
        if name in groups[group]:
            raise ValueError(f"{path}: channel {group}:{name} appears more than once")
        unit, note = axis_unit(s, "ordinate", system, f"{path} ({group}:{name})")
        groups[group][name] = np.real(np.asarray(s["data"], dtype=float)) * (unit.factor * sign)
        notes.setdefault(f"{group}: {note}", []).append(f"{group}:{name}")
        c = str(s.get("id2", "")).strip()
        if c and c.upper() != "NONE" and c not in comments:
            comments.append(c)
    comments.append(_units_note(path, system, t_note, notes, len(sets)))
    try:
        return Recording(t0, groups["u"], groups["y"], groups["v"], groups["a"], comments)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def write_uff_recording(path, rec: Recording, overwrite: bool = False, binary: bool = False) -> Path:
    """Write a ``rom.Recording`` as time histories (datasets 58, function type 1; SI, dataset 164 first).

    The first comment goes to ID line 2 of every dataset (so ``synthetic``
    labels survive a round trip); DOF names need the ``<entity>:<axis>`` form.
    """
    import pyuff

    chans = [(g, d, x) for g, group in rec._groups() for d, x in group.items()]
    if not chans:
        raise ValueError("recording has no channels to write")
    nodes = _node_map([d for _, d, _ in chans])
    comment = (rec.comments[0] if rec.comments else "NONE")[:80] or "NONE"
    sets = [_si_164()]
    for group, name, x in chans:
        ent, direc = _split(name)
        code = _TYPE_OF_GROUP[group]
        sets.append(pyuff.prepare_58(
            binary=int(bool(binary)), id1=f"{group}:{name}", id2=comment, id3="NONE", id4="NONE", id5="NONE",
            func_type=1, ver_num=0, load_case_id=0, rsp_ent_name=ent, rsp_node=nodes[ent], rsp_dir=direc,
            ref_ent_name="NONE", ref_node=0, ref_dir=0, ord_data_type=4, num_pts=rec.t.size, abscissa_spacing=1,
            abscissa_min=float(rec.t[0]), abscissa_inc=rec.dt, abscissa_spec_data_type=17,
            abscissa_axis_units_lab="s", ordinate_spec_data_type=code, ordinate_axis_units_lab=_SI_LABEL[code],
            orddenom_spec_data_type=0, data=np.asarray(x, dtype=float), x=rec.t.astype(float),
        ))
    return _write_sets(path, sets, overwrite)


def read_recording_any(path) -> Recording:
    """A recording by file suffix: ``.uff`` / ``.unv`` (datasets 58, time histories) or CSV (``rom.read_recording``)."""
    import rom

    return read_uff_recording(path) if Path(path).suffix.lower() in (".uff", ".unv") else rom.read_recording(path)


def write_uff_modes(path, result, overwrite: bool = False, coordinates=None, trace_lines=None) -> Path:
    """Write the real mode shapes of a ``ModalResult`` (or a ``rom.ModalROM``) with their geometry.

    The file holds a dataset 164 (SI), the nodes as dataset 2411 (double
    precision coordinates, m), trace lines as datasets 82 and one dataset 55
    per mode (normal-mode data, analysis type 2; modal mass 1 when the shapes
    are mass-normalised, 0 = unknown otherwise; viscous damping ratio;
    frequency in Hz), so that a UFF viewer can animate the modes.

    Args:
        coordinates: ``{entity: (x, y, z)}`` in m for every entity of the DOF
            names.  Default: a schematic layout, the entities 1 m apart on the
            x axis in DOF order (stated in the trace line's ID), for when the
            test geometry is not at hand.
        trace_lines: sequences of entity names, each drawn as one polyline
            (default: one line through all entities in DOF order).
    """
    import pyuff

    model = getattr(result, "model", result)
    phi = np.asarray(model.phi, dtype=float)
    f_hz = np.asarray(model.omega, dtype=float) / (2 * np.pi)
    zeta = np.asarray(model.zeta, dtype=float)
    massn = bool(getattr(result, "mass_normalised", model.meta.get("mass_normalised", True)))
    nodes = _node_map(model.dofs)
    schematic = coordinates is None
    if coordinates is None:
        coordinates = {ent: (float(k), 0.0, 0.0) for k, ent in enumerate(nodes)}
    missing = [e for e in nodes if e not in coordinates]
    if missing:
        raise ValueError(f"coordinates: no (x, y, z) for entities {missing}; give one per entity of the DOF names")
    xyz = np.array([np.asarray(coordinates[e], dtype=float).reshape(-1) for e in nodes])
    if xyz.shape != (len(nodes), 3) or not np.all(np.isfinite(xyz)):
        raise ValueError("coordinates: each entity needs three finite numbers (x, y, z) in m")
    lines = [list(nodes)] if trace_lines is None else [list(tl) for tl in trace_lines]
    for k, tl in enumerate(lines):
        unknown = [e for e in tl if e not in nodes]
        if unknown or len(tl) < 2:
            raise ValueError(f"trace_lines[{k}]: needs at least 2 entities of the DOF names; unknown {unknown}")
    rot = any(_split(d)[1] > 3 for d in model.dofs)
    n_comp = 6 if rot else 3
    node_nums = np.array(list(nodes.values()), dtype=int)
    sets = [_si_164(), pyuff.prepare_2411(
        node_nums=node_nums, def_cs=np.zeros_like(node_nums), disp_cs=np.zeros_like(node_nums),
        color=np.full_like(node_nums, 8), x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2])]
    label = "schematic layout: no coordinates given" if schematic else "trace line"
    for k, tl in enumerate(lines):
        # a polyline through the nodes (a 0 in the list would lift the pen; the move to the first is implied)
        sets.append(pyuff.prepare_82(trace_num=k + 1, n_nodes=len(tl), color=8, id=f"{label} {k + 1}"[:80],
                                     nodes=np.array([nodes[e] for e in tl], dtype=int)))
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
