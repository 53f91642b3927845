"""Landing-gear static identification studies: seed 000 Table 2 as a static test (both readings of its sign),
the admissible Table 2 ROM the drop flies, and the recovery check on the virtual article's static test."""

from __future__ import annotations

import warnings

import numpy as np

import rom
from rom._standins import GEAR_DOFS

from ._admissible import AdmissibleFit, fit_static_admissible
from ._static_test import StaticTest
from ._studies import article_static_test, recovery_fit

TABLE2_READINGS = ("compression", "extension")
"""How seed 000 Table 2's sign is read.  The paper: "vertical downward loads were applied on the junction to
the wheel" with the gear "fixed at the junction to the fuselage"; it does not say whether the gear stood as
installed (then the load pulls the wheel away from the fuselage: *extension*) or inverted on the bench
(then it pushes the wheel toward the fuselage, as the ground does in a drop: *compression*).  The drop
compresses the gear; Table 2 softens slightly with load (secant compliance 0.0268 -> 0.0286 mm/N), as the
virtual article does in compression (it hardens in extension).  Both readings are fitted and reported;
the drop stage flies the compression reading."""

ADMISSIBLE_LOAD_N = 10000.0
"""Load range (N, both directions along Table 2's load) over which the Table 2 ROM's tangent stiffness must be
positive definite: it covers the drop cases' peak tire forces (about 4-9 kN), ten times the tested 1 kN."""


def landing_gear_table_test(reading: str = "extension") -> StaticTest:
    """Seed 000 Table 2 as a StaticTest at ``wheel:z`` (z up, gear axes).

    ``reading="extension"`` (the default, the earlier coding): a downward (-z) load at the wheel junction
    and -z displacement, i.e. the wheel pulled away from the fuselage.  ``"compression"``: the same table
    as an upward (+z) load and displacement, the direction the ground loads the gear in a drop (see
    :data:`TABLE2_READINGS`)."""
    if reading not in TABLE2_READINGS:
        raise ValueError(f"reading must be one of {TABLE2_READINGS}, got {reading!r}")
    d = rom.seed_data("landing_gear")["static_test"]
    f = np.asarray(d["load_n"], float)
    x = np.asarray(d["displacement_mm"], float) * 1e-3
    s = -1.0 if reading == "extension" else 1.0
    how = ("downward load at the wheel: extension" if reading == "extension"
           else "read as an upward load at the wheel: compression, as in a drop")
    return StaticTest({"wheel:z": s * f}, {"wheel:z": s * x}, total_load=f,
                      label=f"seed 000 Table 2 (published static test, {how})")


def identify_gear_table2(lin: rom.ModalROM, quick: bool = False, admissible_load: float = ADMISSIBLE_LOAD_N,
                         readings=TABLE2_READINGS) -> dict[str, AdmissibleFit]:
    """The Table 2 ROM the drop flies: :func:`identification.fit_static_admissible` on each reading of Table 2
    (:data:`TABLE2_READINGS`).  ``lin``: the gear's linear ROM restricted to the modes that move the wheel
    vertically (:func:`rom.gear_vertical_basis`).  Returns {reading: AdmissibleFit}; warnings collected in
    each fit's ``warnings``.  Candidate orders: the first 1..2 driven modes (1 in ``quick``) x {linear, cubic,
    quartic, cubic + quartic potential}, chosen by AICc; leave-one-step-out errors unless ``quick``."""
    fits = {}
    for reading in readings:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fit = fit_static_admissible(lin, landing_gear_table_test(reading), admissible_load=admissible_load,
                                        max_modes=1 if quick else 2, cross_validate=not quick)
        fit.warnings = list(fit.warnings) + [str(w.message) for w in caught if str(w.message) not in fit.warnings]
        fits[reading] = fit
    return fits


def gear_recovery_check(art, n_steps: int = 5, load_scales=None, substeps: int = 2):
    """Issue 5 recovery on the landing-gear article's virtual static test (synthetic stand-in): ramps
    (``n_steps`` each, both signs) to ``load_scales`` (default +-1 kN along wheel:z, +-300 N along wheel:y)
    alone and combined (4 diagonals), fitted with the article's exact modes 1-4 at :data:`rom.GEAR_DOFS`
    and the general form (:func:`identification.recovery_fit`).  Returns (fit, max relative error)."""
    scales = {"wheel:z": 1000.0, "wheel:y": 300.0} if load_scales is None else dict(load_scales)
    test = article_static_test(art, list(GEAR_DOFS), scales, n_steps=n_steps, substeps=substeps)
    return recovery_fit(art.modal_rom(4, list(GEAR_DOFS)), test)
