"""Composite-wing static identification studies: seed 001 Table 3 as a static test, the delivered wing ROM
(structured, monotone cascade), the linear wing ROM the flight flies, and the recovery check on the
virtual wing article's static test."""

from __future__ import annotations

import warnings

import jax
import numpy as np

import rom
from rom._standins import FLIGHT_DOFS, STAND_IN, WING_AREAS, WING_MODES, first_modes, wing_load_distribution

from ._static_structure import fit_static_monotone_cascade
from ._static_test import StaticTest
from ._studies import article_static_test, fit_published, recovery_fit, static_response

MONOTONE_FACTOR = 3.3
"""The wing's tip deflection must grow with the load up to this multiple of Table 3's largest."""
WING_RECOVERY_DOFS = ("tip:z",) + WING_AREAS
"""What the wing article's virtual static test measures."""
WING_RECOVERY_MODES = 8
"""The article's first 8 modes (to ~404 Hz): flap bending 1-3 are modes 1, 4, 7."""


def wing_table_test() -> StaticTest:
    """Seed 001 Table 3: total load over the six areas (stand-in shares, :func:`rom.wing_load_distribution`),
    +z tip displacement."""
    d = rom.seed_data("composite_wing")["static_test"]
    f = np.asarray(d["load_n"], float)
    x = np.asarray(d["displacement_mm"], float) * 1e-3
    return StaticTest.from_distribution(
        f, wing_load_distribution(), {"tip:z": x},
        label="seed 001 Table 3 (published static test; six-area load shares are a stand-in)")


def _sensor_dofs():
    from rom.aero._twist import sensor_pair_layout

    _, _, (le, te) = sensor_pair_layout()
    return le + te


WING_FLIGHT_TORSION_DOFS = ("tip:ry",) + tuple(f"area{i}:ry" for i in range(1, 7))
"""The twist rows the flight wing ROM carries beside :data:`rom.FLIGHT_DOFS` (nose-up, rad), measured from the
virtual modal test's leading/trailing-edge sensor pairs (:func:`rom.aero.with_sensor_twist`)."""


def wing_flight_linear(identified: rom.ModalROM | None = None, article=None):
    """(linear wing ROM with modes 1-4, note): :data:`rom.FLIGHT_DOFS` plus, when the modal test has the
    leading/trailing-edge sensor pairs ``p01:z``..``p12:z``, the twist rows :data:`WING_FLIGHT_TORSION_DOFS`
    measured from them (:func:`rom.aero.with_sensor_twist`; issue 21 point 1): modes 1-4 then include the
    first torsion mode (article mode 2, ~93 Hz), which the strips twist and load.

    From ``identified`` (the modal-identification stage's linear ROM) when it has at least four modes at
    those DOFs, else the virtual article's exact modes at the same DOFs, twist again from its sensor pairs
    (``article``, default ``rom.articles.wing_article()``), else the stand-in (:func:`rom.wing_stand_in`, no
    torsion rows).  An article that cannot be used is reported with a ``UserWarning`` and the stand-in used."""
    from rom.aero import with_sensor_twist

    sensors = _sensor_dofs()
    ident = identified
    if ident is not None and ident.n_modes >= WING_MODES and all(d in ident.dofs for d in FLIGHT_DOFS):
        note = "modes 1-4 identified by the modal-identification stage (virtual modal test of the stand-in article)"
        if all(d in ident.dofs for d in sensors):
            lin = first_modes(ident, FLIGHT_DOFS + sensors, WING_MODES, dict(ident.meta, source=note))
            note += "; twist from its leading/trailing-edge sensor pairs"
            return with_sensor_twist(lin).with_meta(source=note), note
        return first_modes(ident, FLIGHT_DOFS, WING_MODES, dict(ident.meta, source=note + "; no twist: the "
                                                                "modal test has no sensor pairs")), note
    art = article
    if art is None:
        try:
            import rom.articles as articles

            art = articles.wing_article()
        except Exception:  # noqa: BLE001 - articles are optional here; fall back to the stand-in
            art = None
    if art is not None:
        try:
            note = ("exact modes 1-4 of the virtual wing article (stand-in); twist from its leading/trailing-edge "
                    "sensor pairs")
            lin = first_modes(art.modal_rom(WING_MODES, list(FLIGHT_DOFS + sensors)), FLIGHT_DOFS + sensors,
                              WING_MODES, {"source": note})
            return with_sensor_twist(lin).with_meta(source=note), note
        except Exception as exc:  # noqa: BLE001 - the stand-in below is the documented fallback
            warnings.warn(f"wing article unusable ({exc}); using the stand-in ROM", stacklevel=2)
    note = "stand-in ROM (Table 2 frequencies, beam shapes, Table 3 compliance; no twist rows)"
    return first_modes(rom.wing_stand_in(WING_MODES), FLIGHT_DOFS, WING_MODES,
                       {"source": f"{STAND_IN}: {note}"}), note


def identify_wing(model, test, quick=False):
    """The delivered wing ROM: output-error fit of Table 3 with the dominant-mode structural prior, the tip
    deflection kept monotone in the load up to MONOTONE_FACTOR x the largest test load
    (:func:`identification.fit_static_monotone_cascade`).

    Returns (StructuredFit, comparison fits, warnings).  The comparison fits (full run only) are the
    unstructured papers' general form with a weak prior on all 120 coefficients (fits Table 3 more
    closely but is not stable outside it: see the report), the papers' direct form and mode 1 alone.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # monotone to 3.3x the largest test load (penalty), so the 3x check below has a margin
        structured = fit_static_monotone_cascade(model, test, monotone_factor=MONOTONE_FACTOR)
    # (the potential form is left out: on this test its Levenberg-Marquardt stalls near the linear ROM)
    fits, more = ({}, []) if quick else fit_published(model, test, quick=False, kinds=("direct", "mode1"))
    return structured, fits, [str(w.message) for w in caught] + more


def wing_recovery_patterns() -> list:
    """The wing article's virtual static test (STAND-IN): three load distributions, each ramped both ways.

    The Table 3 distribution (stand-in area shares) to Table 3's largest total load (1080 N), and 900 N
    alone on area6 (tip-heavy) and on area4 (mid-span): three independent patterns for the three flap
    bending modes the check's ROM keeps, so its 48 coefficients are determined (rank 48 of 48).  Tip
    deflection up to 170 mm (11 % of the span; Table 3 reaches 72 mm).  Point loads on the inboard
    areas are left out: their local static deflection needs modes far above the ROM's band (a linear
    truncation error of 5 % at area1 for a load on area3 with the first 8 modes), which no polynomial
    in the kept modes can supply."""
    largest = float(np.max(rom.seed_data("composite_wing")["static_test"]["load_n"]))
    share = wing_load_distribution()
    return [{d: largest * s for d, s in share.items()}, {"area6:z": 900.0}, {"area4:z": 900.0}]


def wing_recovery_check(art, compare_flight_basis=True):
    """Issue 5 recovery on the wing article's virtual static test (:func:`wing_recovery_patterns`, five
    steps per ramp): (fit, max relative error, flight-basis comparison {"rel_error", "modes"} or None).

    The ROM keeps the article's flap bending modes 1-3 (modes 1, 4, 7 of its first WING_RECOVERY_MODES;
    the others have no z motion on the load axis).  Modes 1-4 alone -- the flight ROM's basis, two flap
    modes -- stop at 1.8 % on the two-pattern test (Table 3 distribution + area6) whatever the start or
    step budget, and at 1.5 % on a quarter of its range: the static deflection needs the third flap mode
    (linear truncation at the inboard areas 1-7 % with two flap modes, 0.1-3 % with three; the hardening
    moves curvature toward the root).  ``compare_flight_basis`` also fits that basis to show it."""
    test = article_static_test(art, WING_RECOVERY_DOFS, n_steps=5, patterns=wing_recovery_patterns(), substeps=1,
                               label="wing article virtual static test (synthetic stand-in)")
    fit, rel = recovery_fit(art.modal_rom(WING_RECOVERY_MODES, list(WING_RECOVERY_DOFS)), test)
    flight_basis = None
    if compare_flight_basis:
        fit4, rel4 = recovery_fit(art.modal_rom(WING_MODES, list(WING_RECOVERY_DOFS)), test)
        kept = fit4.model.meta["identification"]["static"]["modes"]
        flight_basis = {"rel_error": rel4, "modes": [m + 1 for m in kept]}
    return fit, rel, flight_basis


# ----------------------------------------------------------------------------- admissible wing ROM (issue 21.2)
ADMISSIBLE_LOAD_FACTOR = 4.0
"""Largest load factor the wing ROM must answer physically (issue 21 point 2): the mission and the gusts reach
about 1.5-3.8 g; the admissible range and the monotone check go to 4 g."""


def wing_half_weight_n() -> float:
    """Half the (stand-in) aircraft's weight, N: what one half-wing carries at 1 g (``rom.Aircraft().mass_kg``,
    160 kg, seed 001's maximum weight)."""
    return float(rom.Aircraft().mass_kg * 9.80665 / 2.0)


def wing_loading_paths(model: rom.ModalROM) -> dict:
    """The load distributions the wing ROM is flown under, each a unit-total force vector at ``model.dofs``:

    * ``"table3"``: Table 3's six-area distribution (:func:`rom.wing_load_distribution`), the test's;
    * ``"flight"``: the strip aerodynamics' lift distribution over the areas (``rom.aero.strip_model``'s
      ``lift_fraction`` mapped to the DOFs), the distribution of the mission's and the gusts' air loads.
    """
    from rom.aero import strip_model

    share = wing_load_distribution()
    t3 = np.array([share.get(d, 0.0) for d in model.dofs])
    st = strip_model(model)
    fl = np.asarray(st.force_cols @ st.lift_fraction, float)
    return {"table3": t3 / t3.sum(), "flight": fl / fl.sum()}


def wing_monotone_check(model: rom.ModalROM, paths: dict | None = None, max_load_factor: float = ADMISSIBLE_LOAD_FACTOR,
                        n: int = 81) -> dict:
    """Is the static response monotone along every loading path, from 0 to ``max_load_factor`` g?

    For each path (default :func:`wing_loading_paths`) the static equilibria at ``n`` load factors in
    [0, max_load_factor] (total load n_z x :func:`wing_half_weight_n`) are followed from zero
    (:func:`identification.solve_static`); the path passes when every equilibrium converged and every
    vertical (``:z``) DOF's displacement rises strictly with the load (twist rows are not required to: the loads
    act on the elastic axis).  Returns {"monotone": all paths pass, "max_load_factor",
    "half_weight_n", "paths": {name: {"monotone", "converged", "first_decrease": None or
    {"dof", "load_factor"}, "tip_mm": tip:z at 0, 1, .., max g}}}."""
    paths = wing_loading_paths(model) if paths is None else paths
    w2 = wing_half_weight_n()
    nz = np.linspace(0.0, float(max_load_factor), int(n))
    out = {}
    for name, shape in paths.items():
        shape = np.asarray(shape, float)
        if shape.shape != (model.n_dofs,):
            raise ValueError(f"path {name!r} must be a force vector of length {model.n_dofs} (model.dofs)")
        y, converged = static_response(model, (nz * w2)[:, None] * shape[None, :])
        conv = bool(np.all(converged) and np.all(np.isfinite(y)))
        d = np.diff(y, axis=0)
        first = None
        for i, dof in enumerate(model.dofs):
            if not dof.endswith(":z"):
                continue  # twist rows: a vertical load on the elastic axis need not twist the wing
            bad = np.flatnonzero(~(d[:, i] > 0))
            if bad.size and (first is None or nz[bad[0] + 1] < first["load_factor"]):
                first = {"dof": dof, "load_factor": float(nz[bad[0] + 1])}
        whole = np.flatnonzero(np.isclose(nz, np.round(nz)))
        tip = y[whole, model.dof_index("tip:z")] if "tip:z" in model.dofs else y[whole, 0]
        out[name] = {"monotone": conv and first is None, "converged": conv, "first_decrease": first,
                     "tip_mm": (1e3 * tip).tolist(), "load_factors": nz[whole].tolist()}
    return {"monotone": all(p["monotone"] for p in out.values()), "max_load_factor": float(max_load_factor),
            "half_weight_n": w2, "n_points": int(n), "paths": out}


def identify_wing_admissible(model: rom.ModalROM, test: StaticTest | None = None, quick: bool = False,
                             max_load_factor: float = ADMISSIBLE_LOAD_FACTOR, order: tuple | None = None):
    """The delivered wing ROM (issue 21 point 2): Table 3 fitted with :func:`identification.fit_static_admissible`
    (conservative potential in the modes the test drives, tangent positive definite for loads within
    +-``max_load_factor`` x :func:`wing_half_weight_n` along the test's distribution, order by AICc, MAP with
    the default Gaussian prior, Laplace posterior), then checked with :func:`wing_monotone_check`.

    ``model``: the linear wing ROM (modes 1-4 at :data:`rom.FLIGHT_DOFS`); ``quick``: one driven mode only
    (4 candidate orders instead of 7); ``order=(n_modes, terms)`` skips the selection (as in
    :func:`identification.fit_static_admissible`).  Returns (AdmissibleFit, monotone check); the model's
    ``meta["validity"]`` is the tested range, ``meta["admissible"]`` the range with a positive-definite
    tangent, ``meta["monotone_check"]`` the check."""
    from ._admissible import fit_static_admissible

    test = wing_table_test() if test is None else test
    load = float(max_load_factor) * wing_half_weight_n()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = fit_static_admissible(model, test, admissible_load=load, max_modes=1 if quick else 2,
                                    cross_validate=False, order=order)
    fit.warnings = list(fit.warnings) + [str(w.message) for w in caught if str(w.message) not in fit.warnings]
    check = wing_monotone_check(fit.model, max_load_factor=max_load_factor)
    fit.model = fit.model.with_meta(monotone_check=check)
    return fit, check


# ----------------------------------------------------------------------------- torsion (issue 21 point 1)
def wing_torque_distribution() -> dict:
    """{area<i>:ry: share} of a torque spread like a uniform section pitching moment (q c^2 Cm per unit span,
    i.e. in proportion to strip area x chord of :class:`rom.aero.WingPlanform`), shares summing to 1."""
    from rom.aero import TWIST_DOFS, WingPlanform

    pf = WingPlanform()
    edges, y = pf.stations()
    w = pf.chord(y) ** 2 * np.diff(edges)
    return {d: float(s) for d, s in zip(TWIST_DOFS, w / w.sum())}


def wing_torsion_check(model: rom.ModalROM, article=None, torque_nm: float = 10.0, freq_tol: float = 0.05) -> dict:
    """Consistency check of a wing ROM's twist rows (measured from sensor pairs, :func:`rom.aero.with_sensor_twist`)
    against the stand-in article's true rotations (the article is the reference; its FE model is synthetic).

    * Modes: each torsion mode of ``model`` (:func:`rom.aero.torsion_modes`) is matched to the article's mode of the
      nearest frequency (within ``freq_tol``); its ``area<i>:ry`` rows against the article's (sign aligned):
      relative error ||theta_rom - theta_art|| / ||theta_art|| and MAC.
    * Static twist: ``torque_nm`` spread over the strips like a uniform pitching moment
      (:func:`wing_torque_distribution`), applied at ``area<i>:ry``: the ROM's linear static twist
      (phi Omega^-2 phi^T f; its modes only) against the article's FE solution (all its DOFs), at the six strips.

    Returns {"torsion_modes": [...], "static_twist": {...}, "reference": ...}."""
    from rom.aero import TWIST_DOFS, torsion_modes

    if article is None:
        import rom.articles as articles

        article = articles.wing_article()
    missing = [d for d in TWIST_DOFS if d not in model.dofs]
    if missing:
        raise ValueError(f"model has no twist rows {missing}; build them with rom.aero.with_sensor_twist")
    n_art = 12
    truth = article.modal_rom(n_art, list(TWIST_DOFS))
    f_art = np.asarray(truth.omega) / (2 * np.pi)
    tt_all = np.asarray(truth.phi)
    phi = np.asarray(model.phi)
    rows = [model.dof_index(d) for d in TWIST_DOFS]
    modes = []
    for r in torsion_modes(model):
        f = float(model.omega[r]) / (2 * np.pi)
        k = int(np.argmin(np.abs(f_art - f)))
        tw, tt = phi[rows, r], tt_all[:, k]
        s = 1.0 if tw @ tt >= 0 else -1.0
        mac = float((tw @ tt) ** 2 / ((tw @ tw) * (tt @ tt)))
        modes.append({"mode": r + 1, "frequency_hz": f, "article_mode": k + 1, "article_frequency_hz": float(f_art[k]),
                      "frequency_matched": bool(abs(f_art[k] - f) <= freq_tol * f_art[k]),
                      "twist_rel_error": float(np.linalg.norm(s * tw - tt) / np.linalg.norm(tt)), "mac": mac})
    share = wing_torque_distribution()
    torque = np.array([share[d] for d in TWIST_DOFS]) * float(torque_nm)
    f_rom = np.zeros(model.n_dofs)
    f_rom[rows] = torque
    w2 = np.asarray(model.omega) ** 2
    rom_twist = phi[rows] @ ((phi.T @ f_rom) / w2)
    fe = np.asarray(article.load_vector({d: [t] for d, t in zip(TWIST_DOFS, torque)}))[0]
    # one compiled evaluation: op by op, the element loop compiled ~140 small XLA programs (~8 s on 2 cores)
    k_fe = np.asarray(jax.jit(lambda u: article.tangent_stiffness(u))(np.zeros(article.n_free)))
    art_twist = article.observation_matrix(TWIST_DOFS) @ np.linalg.solve(k_fe, fe)
    rel = np.abs(rom_twist - art_twist) / np.abs(art_twist[-1])
    return {
        "torsion_modes": modes,
        "static_twist": {
            "torque_nm": float(torque_nm), "distribution": "uniform section pitching moment (strip area x chord)",
            "rom_twist_deg": np.degrees(rom_twist).tolist(), "article_twist_deg": np.degrees(art_twist).tolist(),
            "tip_strip_rel_error": float(abs(rom_twist[-1] - art_twist[-1]) / abs(art_twist[-1])),
            "max_error_rel_to_tip_strip": float(rel.max()),
            "rom_modes": int(model.n_modes),
        },
        "reference": "the virtual wing article's FE rotations (synthetic stand-in truth): a consistency check of the "
                     "sensor-pair twist identification, not a validation against a measured wing",
    }
