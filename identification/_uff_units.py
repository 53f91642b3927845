"""Units of UFF dataset 58 axes, converted to SI.

A dataset-58 axis (abscissa, ordinate numerator, ordinate denominator) states
its unit in three ways, used here in the order of precedence of the UFF
definition (Record 8, note: "if fields 5 and 6 are supplied, they take
precedence over program generated labels and units"):

1. the axis units label (``"g"``, ``"mm/s^2"``, ``"lbf"``, ``"g/N"`` ...),
   parsed into an SI factor and a dimension, and checked against the
   dimension that the specific data type implies;
2. otherwise the file's unit system of dataset 164 (length and force factors,
   "to convert from universal file units to SI divide by the factor") applied
   to the dimension of the specific data type (displacement: length,
   acceleration: length / s^2, force: force ...);
3. for a *general* specific data type (1), the length / force unit exponents
   of the record in that unit system.

Without label and dataset 164 an axis is taken as SI, as before.  Dimensions
are exponents of (m, N, s); time is in seconds in every UFF unit system.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

G0 = 9.80665  # m/s^2, standard gravity (the "g" of accelerometer exports)
LBF = 4.4482216152605  # N

# unit symbol -> (SI factor, dimension exponents of (m, N, s))
_UNITS = {
    "m": (1.0, (1, 0, 0)), "mm": (1e-3, (1, 0, 0)), "cm": (1e-2, (1, 0, 0)), "um": (1e-6, (1, 0, 0)),
    "µm": (1e-6, (1, 0, 0)), "km": (1e3, (1, 0, 0)), "in": (0.0254, (1, 0, 0)), "ft": (0.3048, (1, 0, 0)),
    "mil": (2.54e-5, (1, 0, 0)),
    "n": (1.0, (0, 1, 0)), "kn": (1e3, (0, 1, 0)), "mn": (1e-3, (0, 1, 0)), "lbf": (LBF, (0, 1, 0)),
    "lb": (LBF, (0, 1, 0)), "kgf": (G0, (0, 1, 0)), "kip": (1e3 * LBF, (0, 1, 0)),
    "s": (1.0, (0, 0, 1)), "sec": (1.0, (0, 0, 1)), "ms": (1e-3, (0, 0, 1)),
    "hz": (1.0, (0, 0, -1)), "khz": (1e3, (0, 0, -1)),
    "g": (G0, (1, 0, -2)), "kg": (1.0, (-1, 1, 2)), "pa": (1.0, (-2, 1, 0)), "kpa": (1e3, (-2, 1, 0)),
    "mpa": (1e6, (-2, 1, 0)), "psi": (LBF / 0.0254**2, (-2, 1, 0)),
}
# The "mN" / "MN" ambiguity after lower-casing: millinewton is the test-lab unit; "Mpa" vs "mPa" likewise MPa.

# specific data type (Record 8 field 1) -> dimension; None: dimension from the unit exponents (general)
TYPE_DIMS = {
    1: None, 2: (-2, 1, 0), 3: (0, 0, 0), 8: (1, 0, 0), 9: (0, 1, 0), 11: (1, 0, -1), 12: (1, 0, -2),
    13: (0, 1, 0), 15: (-2, 1, 0), 16: (-1, 1, 2), 17: (0, 0, 1), 18: (0, 0, -1),
}
_TYPE_NAMES = {1: "general", 2: "stress", 3: "strain", 8: "displacement", 9: "reaction force", 11: "velocity",
               12: "acceleration", 13: "excitation force", 15: "pressure", 16: "mass", 17: "time", 18: "frequency"}
_SI_NAMES: dict[tuple[int, ...], str] = {(1, 0, 0): "m", (0, 1, 0): "N", (0, 0, 1): "s", (0, 0, -1): "Hz", (1, 0, -1): "m/s",
             (1, 0, -2): "m/s^2", (-2, 1, 0): "Pa", (-1, 1, 2): "kg", (0, 0, 0): "1", (1, -1, 0): "m/N",
             (1, -1, -1): "m/s/N", (1, -1, -2): "m/s^2/N"}


def si_name(dims) -> str:
    dims = tuple(int(d) for d in dims)
    if dims in _SI_NAMES:
        return _SI_NAMES[dims]
    return " ".join(f"{u}^{e}" for u, e in zip(("m", "N", "s"), dims) if e) or "1"


@dataclass(frozen=True)
class Unit:
    factor: float  # multiply a file value by this to get SI
    dims: tuple[int, ...]  # exponents of (m, N, s)


_TOKEN = re.compile(r"\s*(\(|\)|\*|/|\^|\.|-?\d+|[A-Za-zµ]+)")


def parse_unit(text: str) -> Unit:
    """Parse a unit label such as ``"g"``, ``"mm/s^2"``, ``"m/s2/N"``, ``"(m/s^2)/N"``, ``"in/lbf"``."""
    s = str(text).strip().replace("²", "^2").replace("³", "^3").replace("**", "^").replace("·", "*")
    pos, tokens = 0, []
    while pos < len(s):
        m = _TOKEN.match(s, pos)
        if not m or m.end() == pos:
            raise ValueError(f"unit label {text!r}: cannot read {s[pos:]!r}")
        tokens.append(m.group(1))
        pos = m.end()
    tokens = [t for t in tokens if t.strip()]
    k = 0

    def power(u: Unit, e: int) -> Unit:
        return Unit(u.factor**e, tuple(d * e for d in u.dims))

    def mul(a: Unit, b: Unit) -> Unit:
        return Unit(a.factor * b.factor, tuple(x + y for x, y in zip(a.dims, b.dims)))

    def atom() -> Unit:
        nonlocal k
        if k >= len(tokens):
            raise ValueError(f"unit label {text!r} ends early")
        t = tokens[k]
        k += 1
        if t == "(":
            u = expr()
            if k >= len(tokens) or tokens[k] != ")":
                raise ValueError(f"unit label {text!r}: unbalanced parenthesis")
            k += 1
        elif t == "1":
            u = Unit(1.0, (0, 0, 0))
        elif re.fullmatch(r"[A-Za-zµ]+", t):
            key = t.lower()
            if key not in _UNITS:
                raise ValueError(f"unit label {text!r}: unknown unit {t!r} (known: {', '.join(sorted(_UNITS))})")
            u = Unit(*_UNITS[key])
        else:
            raise ValueError(f"unit label {text!r}: unexpected {t!r}")
        if k < len(tokens) and tokens[k] == "^":
            k += 1
        if k < len(tokens) and re.fullmatch(r"-?\d+", tokens[k]):  # "s^2" or "s2"
            u = power(u, int(tokens[k]))
            k += 1
        return u

    def expr() -> Unit:
        nonlocal k
        u = atom()
        while k < len(tokens) and tokens[k] in ("*", "/", "."):
            op = tokens[k]
            k += 1
            v = atom()
            u = mul(u, power(v, -1) if op == "/" else v)
        return u

    u = expr()
    if k != len(tokens):
        raise ValueError(f"unit label {text!r}: unexpected {tokens[k]!r}")
    return u


@dataclass(frozen=True)
class UnitSystem:
    """Dataset 164: SI value = file value / factor."""

    length: float = 1.0
    force: float = 1.0
    name: str = "SI"

    @property
    def is_si(self) -> bool:
        return abs(self.length - 1.0) < 1e-12 and abs(self.force - 1.0) < 1e-12

    def factor(self, dims) -> float:
        return float(self.length ** (-dims[0]) * self.force ** (-dims[1]))


def unit_system(dataset_164: dict | None) -> UnitSystem:
    if dataset_164 is None:
        return UnitSystem()
    length, force = float(dataset_164.get("length", 1.0)), float(dataset_164.get("force", 1.0))
    if not (np.isfinite(length) and np.isfinite(force) and length > 0 and force > 0):
        raise ValueError(f"dataset 164: unit factors must be positive, got length {length}, force {force}")
    name = str(dataset_164.get("units_description", "")).strip() or f"code {dataset_164.get('units_code')}"
    return UnitSystem(length, force, name)


def _label(s: dict, axis: str) -> str:
    lab = str(s.get(f"{axis}_axis_units_lab", "")).strip()
    return "" if lab.upper() in ("", "NONE") else lab


def axis_unit(s: dict, axis: str, system: UnitSystem, where: str) -> tuple[Unit, str]:
    """SI conversion of one axis (``abscissa``, ``ordinate``, ``orddenom``) of a dataset-58 dict."""
    code = int(s.get(f"{axis}_spec_data_type", 0))
    expected = TYPE_DIMS.get(code)
    if code == 1 or (expected is None and code not in TYPE_DIMS):
        exps = tuple(int(s.get(f"{axis}_{q}_unit_exp", 0)) for q in ("len", "force"))
        expected = None if code != 1 else (exps[0], exps[1], 0)
    label = _label(s, axis)
    if label:
        u = parse_unit(label)
        if expected is not None and u.dims != expected:
            raise ValueError(f"{where}: {axis} units label {label!r} ({si_name(u.dims)}) does not fit its data type "
                             f"{code} ({_TYPE_NAMES.get(code, 'unknown')}, {si_name(expected)})")
        return u, f"{label} -> {si_name(u.dims)} (x {u.factor:.10g})" if u.factor != 1 else f"{label} (SI)"
    if expected is None:  # unknown type, no label: take as SI
        return Unit(1.0, (0, 0, 0)), "unknown unit, taken as SI"
    f = system.factor(expected)
    if system.is_si:
        return Unit(1.0, expected), f"{si_name(expected)} (SI)"
    return Unit(f, expected), f"{si_name(expected)} in file units '{system.name}' (x {f:.10g})"


def frf_unit(s: dict, system: UnitSystem, where: str) -> tuple[float, tuple[int, ...], str]:
    """SI factor, dimension and note of an FRF (ordinate numerator over denominator).

    A numerator label may hold the whole ratio (``"g/N"``) with a denominator
    label ``NONE``; it is recognised by its dimension.
    """
    num_code, den_code = int(s.get("ordinate_spec_data_type", 0)), int(s.get("orddenom_spec_data_type", 0))
    num_dims, den_dims = TYPE_DIMS.get(num_code), TYPE_DIMS.get(den_code)
    label = _label(s, "ordinate")
    if label and num_dims and den_dims and not _label(s, "orddenom"):
        u = parse_unit(label)
        ratio = tuple(a - b for a, b in zip(num_dims, den_dims))
        if u.dims == ratio:
            return u.factor, ratio, f"ordinate {label} -> {si_name(ratio)} (x {u.factor:.10g})"
    num, num_note = axis_unit(s, "ordinate", system, where)
    if den_code == 0:
        return num.factor, num.dims, f"ordinate {num_note}"
    den, den_note = axis_unit(s, "orddenom", system, where)
    dims = tuple(a - b for a, b in zip(num.dims, den.dims))
    factor = num.factor / den.factor
    return factor, dims, f"ordinate {num_note} per {den_note}: {si_name(dims)} x {factor:.10g}"
