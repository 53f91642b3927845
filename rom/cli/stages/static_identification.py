"""Stage: nonlinear modal stiffness from the published static tests (seed 000 Table 2, seed 001 Table 3).

The linear part comes from the modal-identification stage
(``ctx.artifacts["landing_gear_identified_linear"]``), else from the virtual
article's exact modes (``ctx.artifacts["landing_gear_article"]`` /
``["wing_article"]``, or ``rom.articles``), else from the documented
STAND-IN ROMs below (:func:`landing_gear_stand_in`, :func:`wing_stand_in`).
The published tables are fitted with the output-error estimator (and the
papers' direct form for comparison); with one measured point and one load
direction only a few coefficient combinations are determined, which the
identifiability report says, and a small zero-mean prior fixes the rest.

The wing ROM (``ctx.artifacts["wing_rom"]``, flown by the flight and gust
stages) is modes 1-4 at ``tip:z`` and the six load areas, with nose-up twist
rows ``tip:ry`` / ``area<i>:ry`` measured from the virtual modal test's
leading/trailing-edge sensor pairs (issue 21 point 1; :func:`rom.aero.with_sensor_twist`,
checked against the article's rotations in ``composite_wing.torsion``), identified from
Table 3 with :func:`identification.identify_wing_admissible` (issue 21 point 2;
:func:`identification.fit_static_admissible`, as for the landing gear): a
conservative potential in the modes the test drives, tangent stiffness positive
definite for loads within +-4 g (``ADMISSIBLE_LOAD_FACTOR`` x half the aircraft's
weight, both directions), order by AICc, MAP with the stated prior, Laplace
posterior in the model file; then :func:`identification.wing_monotone_check`
(static response rising along the Table 3 and the flight load distributions,
0-4 g).  The earlier delivered ROM, the monotone cascade of
:func:`identification.identify_wing` (:func:`identification.fit_static_monotone_cascade`:
the papers' general form with a structural prior, q1^2, q1^3 in modes 1 and
4, the tip kept rising to MONOTONE_FACTOR x the largest test load), is fitted
beside it for comparison (``static_structure``, its check in
``static_admissible.cascade_monotone_check``): its mode-4 terms cancel mode 1
at the tip, so its tip deflection plateaus beyond the test and falls under the
flight distribution near 4 g.  The unstructured fit of all 120 coefficients
matches Table 3 more closely but softens mode 1 beyond the table and has
spurious equilibria (full run: shown for comparison).

Recovery checks (issue 5, full run): each article's own virtual static test is
fitted with its exact modes and the general form (:func:`identification.recovery_fit`,
:func:`identification.gear_recovery_check`, :func:`identification.wing_recovery_check`); the
largest displacement error per DOF is reported against the < 1 % target
(``landing_gear.static_recovery_rel_error``, ``composite_wing.static_recovery_rel_error``,
fractions).  The wing's check keeps flap bending modes 1-3 (article modes 1, 4,
7) and loads three distributions (:func:`identification.wing_recovery_patterns`): with modes
1-4 (two flap modes) the article's static deflection is out of reach by modal
truncation, not by the cubic's order or the optimiser.

The science (stand-ins, table tests, fits, recovery and equilibrium checks) lives in the library
(``rom._standins``, ``identification._studies``, ``identification._gear_studies``,
``identification._wing_studies``); this stage only picks the linear parts from the context, calls them,
writes the models and figures and the report.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

import identification
import rom
from identification._gear_studies import ADMISSIBLE_LOAD_N
from identification._wing_studies import ADMISSIBLE_LOAD_FACTOR, MONOTONE_FACTOR, WING_RECOVERY_MODES
from rom._files import save_figure
from rom._standins import FLIGHT_DOFS, GEAR_DOFS, STAND_IN, WING_MODES  # noqa: F401 - re-exported for the stages

TITLE = "Static identification: quadratic/cubic modal stiffness from Table 2 (gear) and Table 3 (wing)"

TARGET_MM = {"landing_gear": 0.33, "composite_wing": 0.26}
PUBLISHED_LINEAR_MM = {"landing_gear": 0.43, "composite_wing": 2.9}


def _article(ctx, key, factory):
    art = ctx.artifacts.get(key)
    if art is not None:
        return art
    try:
        import rom.articles as articles

        return getattr(articles, factory)()
    except Exception:  # noqa: BLE001 - articles are optional here; fall back to the stand-in
        return None


def _linear_models(ctx):
    """(gear ROM, wing ROM, notes) from the modal-ID stage, the articles, or the stand-ins."""
    notes = {}
    gear = ctx.artifacts.get("landing_gear_identified_linear")
    if gear is not None:
        gear = gear.linear()
        notes["landing_gear"] = "linear ROM identified by the modal-identification stage"
    else:
        art = _article(ctx, "landing_gear_article", "landing_gear_article")
        try:
            gear = art.modal_rom(4, list(GEAR_DOFS)) if art is not None else None
            notes["landing_gear"] = "exact modes of the virtual landing-gear article (stand-in)"
        except Exception as exc:  # noqa: BLE001
            ctx.log(f"landing-gear article unusable ({exc}); using the stand-in ROM")
            gear = None
    if gear is None:
        gear = rom.landing_gear_stand_in(4)
        notes["landing_gear"] = "stand-in ROM (Table 1 frequencies, Table 2 compliance)"
    wing, notes["composite_wing"] = wing_flight_linear(ctx)
    return gear, wing, notes


def wing_flight_linear(ctx):
    """(linear wing ROM at FLIGHT_DOFS with modes 1-4, note): :func:`identification.wing_flight_linear` with
    the modal-identification stage's ROM and the context's wing article (else ``rom.articles``'s)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = identification.wing_flight_linear(ctx.artifacts.get("wing_identified_linear"),
                                                ctx.artifacts.get("wing_article"))
    for w in caught:
        ctx.log(str(w.message))
    return out


def _wing_note(structured, model, ok, mono, y_max) -> str:
    """Report text on the monotone cascade (the earlier delivered wing ROM, now a comparison)."""
    st = structured.structure
    d = st.dominant + 1
    others = ", ".join(str(m + 1) for m in st.driven if m != st.dominant)
    text = (f"Comparison -- the earlier delivered wing ROM, the monotone cascade: modes 1-{model.n_modes} at "
            f"{', '.join(FLIGHT_DOFS)}; the test drives "
            f"modes {[m + 1 for m in st.driven]} (linear shares "
            f"{', '.join(f'{st.shares[m]:.3g}' for m in st.driven)} of the tip displacement), so only the pure "
            f"q{d}^2, q{d}^3 terms of these rows are free and every other coefficient is fixed at zero by the prior "
            "(the test says nothing about them). ")
    unc = structured.unconstrained
    if unc:
        text += (f"The same coefficients fitted without a constraint reach RMS {unc['rms_mm']:.3f} mm, but the "
                 f"shape terms (mode {others} driven by q{d}^2, q{d}^3) then make the tip deflection turn over "
                 "at ~1.35x the largest test load (a polynomial extrapolation, not physics); the delivered fit "
                 f"penalises any decrease of the tip deflection up to {MONOTONE_FACTOR}x the largest test load "
                 f"and keeps mode {d}'s own restoring force monotone (b >= 0, a^2 < 3 w^2 b). Its linear part "
                 "starts from Table 3's small-load slope because the virtual article is calibrated with that "
                 "slope imposed (rom.articles._wing.wing_calibration). ")
    text += (f"Free coefficients: {', '.join(f'{k} = {v:.4g}' for k, v in structured.coefficients.items())}. "
             f"Static equilibria from 0 to 3x the largest test load: all converged {ok}; the tip displacement "
             f"grows up to {mono:.2f}x the test load ({y_max * 1e3:.0f} mm)"
             + (" and falls beyond it: the polynomial shape term is an extrapolation there (the flight section "
                "compares the flight's peak tip deflection with the tested range)." if mono < 3.0 else "."))
    return text


@dataclass(frozen=True)
class _AdmissibleView:
    """The admissible fit as identification.plot_static_fit reads a fit (and the identifiability row)."""

    test: identification.StaticTest
    model: rom.ModalROM
    rms: float
    rms_linear: float
    predicted: np.ndarray
    method: str
    identifiability: dict


def _admissible_view(fit) -> _AdmissibleView:
    chosen = next(r for r in fit.order if r.get("chosen"))
    return _AdmissibleView(test=fit.test, model=fit.model, rms=fit.rms, rms_linear=fit.rms_linear,
                           predicted=fit.predicted, method="admissible potential (MAP)",
                           identifiability={"rank": chosen.get("rank", chosen["k"]), "n_params": chosen["k"],
                                            "n_data": int(np.asarray(fit.test.displacement_matrix()).size),
                                            "condition_number": None})


def _wing_admissible_summary(fit, check, cascade_check, model) -> dict:
    """composite_wing.static_admissible: the delivered (admissible) wing ROM, its ranges and both monotone checks."""
    s = fit.summary()
    validity = model.meta.get("validity") or {}
    return {
        "delivered": True,
        "modes": s["modes"], "terms": s["terms"], "coefficients": s["coefficients"],
        "coefficients_scaled_std": s["coefficients_scaled_std"],
        "rms_mm": s["rms_mm"], "rms_mm_without_prior": s["rms_mm_without_prior"],
        "rms_mm_linear_rom": s["rms_mm_linear_rom"], "noise_std_mm": s["noise_std_mm"], "criterion": s["criterion"],
        "order_selection": [{k: r.get(k) for k in ("modes", "terms", "k", "rms_mm", "aicc", "bic", "determined",
                                                   "admissible", "chosen")} for r in s["order_selection"]],
        "prior": s["prior"],
        "admissible": {k: fit.admissible[k] for k in ("admissible", "load_range_n", "min_tangent_ratio_fine_grid",
                                                      "exactly_one_equilibrium", "n_loads", "summary")},
        "admissible_load_factor": ADMISSIBLE_LOAD_FACTOR,
        "validity_range": {"tip_mm": [1e3 * validity.get("y_min", {}).get("tip:z", 0.0),
                                      1e3 * validity.get("y_max", {}).get("tip:z", 0.0)],
                           "total_area_load_n": float(sum((validity.get("load_max") or {}).values())),
                           "q_max": validity.get("q_max"), "source": validity.get("source")},
        "monotone_check": check,
        "cascade_monotone_check": cascade_check,
        "warnings": list(fit.warnings),
    }


def _wing_torsion(ctx, model) -> tuple[dict, str]:
    """composite_wing.torsion (issue 21 point 1) and its report text: the twist rows of the delivered wing ROM
    (from the virtual modal test's leading/trailing-edge sensor pairs), its torsion modes, and
    :func:`identification.wing_torsion_check` against the wing article's true rotations (a consistency check
    against the synthetic stand-in, not a validation)."""
    from rom.aero import TWIST_DOFS, torsion_modes

    if not all(d in model.dofs for d in TWIST_DOFS):
        why = "the wing ROM has no twist rows (its linear part has no leading/trailing-edge sensor pairs)"
        return {"carried": False, "reason": why}, f"Torsion: not carried -- {why}."
    tors = torsion_modes(model)
    out = {"carried": True, "twist_dofs": list(TWIST_DOFS) + ["tip:ry"],
           "twist_from": (model.meta.get("torsion") or {}).get("twist_from"),
           "torsion_modes": [{"mode": r + 1, "frequency_hz": float(model.omega[r]) / (2 * np.pi)} for r in tors]}
    out["torsion_frequency_hz"] = out["torsion_modes"][0]["frequency_hz"] if tors else None
    text = (f"Torsion (issue 21 point 1): the wing ROM carries nose-up twist rows {', '.join(TWIST_DOFS)} (strip "
            "centres) and tip:ry, measured from the virtual modal test's leading/trailing-edge sensor pairs "
            "(theta = (z_LE - z_TE) / (x_TE - x_LE), 10 % / 80 % chord, elastic axis 35 %; cubic spline to the strip "
            "centres, rom.aero.with_sensor_twist); torsion modes "
            + (", ".join(f"{m['mode']} ({m['frequency_hz']:.1f} Hz)" for m in out["torsion_modes"]) or "none") + ".")
    art = _article(ctx, "wing_article", "wing_article")
    if art is None:
        return out, text + " No wing article to check the twist against."
    try:
        chk = identification.wing_torsion_check(model, art)
    except Exception as exc:  # noqa: BLE001 - reported, the stage goes on
        out["identified_vs_article"] = {"status": f"failed: {type(exc).__name__}: {exc}"}
        return out, text + f" Check against the article failed: {type(exc).__name__}: {exc}."
    out["identified_vs_article"] = chk
    st = chk["static_twist"]
    text += (" Consistency check against the stand-in article's FE rotations (the reference; synthetic): "
             + "; ".join(f"mode {m['mode']} vs article mode {m['article_mode']} ({m['article_frequency_hz']:.1f} Hz): "
                         f"twist shape error {100 * m['twist_rel_error']:.2f} %, MAC {m['mac']:.5f}"
                         for m in chk["torsion_modes"])
             + f"; linear static twist under {st['torque_nm']:g} N m spread like a uniform pitching moment: "
             f"{st['rom_twist_deg'][-1]:.3f} deg at the tip strip (article {st['article_twist_deg'][-1]:.3f} deg, "
             f"{100 * st['tip_strip_rel_error']:.1f} %; largest strip error {100 * st['max_error_rel_to_tip_strip']:.1f} % "
             f"of the tip's, {st['rom_modes']} ROM modes).")
    return out, text


def _wing_admissible_note(fit, check, cascade_check, structured) -> str:
    """Report text: the delivered admissible wing ROM against the monotone cascade."""
    def first(c):
        bad = [(n, p["first_decrease"]) for n, p in c["paths"].items() if p["first_decrease"]]
        return "none" if not bad else "; ".join(f"{n}: {d['dof']} falls from {d['load_factor']:.2f} g" for n, d in bad)

    tips = " / ".join(f"{n} {', '.join(f'{t:.0f}' for t in p['tip_mm'])} mm" for n, p in check["paths"].items())
    ctips = " / ".join(f"{n} {', '.join(f'{t:.0f}' for t in p['tip_mm'])} mm"
                       for n, p in cascade_check["paths"].items())
    return (f"Wing ROM delivered to flight/gust (issue 21 point 2): identification.fit_static_admissible on Table 3 -- "
            f"conservative potential in modes {[m + 1 for m in fit.modes]} ({', '.join(fit.names)}), chosen by "
            f"{ {'aicc': 'AICc', 'bic': 'BIC', 'loo': 'LOO'}[fit.criterion]} among {len(fit.order)} candidate orders, "
            "tangent positive definite for loads "
            f"within +-{fit.admissible['load_range_n'][1]:.0f} N (+-{ADMISSIBLE_LOAD_FACTOR:g} g x half the weight, both "
            f"directions; {fit.admissible['summary']}); RMS {fit.rms * 1e3:.3f} mm on Table 3 (cascade "
            f"{structured.rms * 1e3:.3f} mm, linear ROM {fit.rms_linear * 1e3:.2f} mm, target "
            f"{TARGET_MM['composite_wing']} mm). Validity range (tested): tip 0..{1e3 * fit.test.displacement_matrix().max():.1f} mm "
            f"under 0..{float(np.max(fit.test.load_axis())):.0f} N. Monotone check, static equilibria at "
            f"{check['n_points']} load factors 0-{check['max_load_factor']:g} g (x {check['half_weight_n']:.0f} N) "
            f"along the Table 3 and the flight (strip lift) distributions: admissible ROM monotone "
            f"**{check['monotone']}** (first decrease: {first(check)}; tip at 0, 1, .., 4 g: {tips}); monotone "
            f"cascade monotone **{cascade_check['monotone']}** (first decrease: {first(cascade_check)}; tip: {ctips}).")


def _table2_summary(fit) -> dict:
    s = fit.summary()
    basis = fit.model.meta.get("modes_of_the_modal_test")
    return {
        "reading": fit.test.label,
        "modes": s["modes"],
        "modes_of_the_modal_test": [basis[m] for m in fit.modes] if basis else s["modes"],
        "terms": s["terms"],
        "coefficients": s["coefficients"],
        "rms_mm": s["rms_mm"],
        "rms_mm_without_prior": s["rms_mm_without_prior"],
        "rms_mm_linear_rom": s["rms_mm_linear_rom"],
        "noise_std_mm": s["noise_std_mm"],
        "noise_source": s["noise_source"],
        "criterion": s["criterion"],
        "order_selection": [
            {
                k: v
                for k, v in r.items()
                if k
                in (
                    "modes",
                    "terms",
                    "k",
                    "rms_mm",
                    "aicc",
                    "bic",
                    "loo_rms_mm",
                    "determined",
                    "admissible",
                    "chosen",
                    "note",
                )
            }
            for r in s["order_selection"]
        ],
        "prior": s["prior"],
        "admissible": {
            k: fit.admissible[k]
            for k in (
                "admissible",
                "load_range_n",
                "min_tangent_ratio_fine_grid",
                "exactly_one_equilibrium",
                "n_loads",
                "summary",
            )
        },
        "warnings": list(fit.warnings),
    }


def _table2_lines(fits) -> list:
    lines = ["\n### Landing gear: the admissible Table 2 ROM (flown by the drop stage)\n",
             ("Table 2's sign: the paper loads the wheel junction \"vertically downward\" with the gear fixed at the "
             "fuselage junction and does not say whether the gear stood as installed (extension) or inverted "
             "(compression, the drop's direction). Both readings are fitted; the drop flies the compression "
             "reading. Fit: conservative potential in the modes the test drives, tangent stiffness positive "
             f"definite for loads within +-{ADMISSIBLE_LOAD_N:g} N (both directions), order by AICc, MAP with the "
             "stated prior, Laplace posterior stored in the model file (top-level `posterior`).\n"),
             "| reading | modes | terms | RMS (mm) | linear ROM (mm) | noise std (mm) | admissible check |",
             "|---|---|---|---|---|---|---|"]
    for reading, fit in fits.items():
        lines.append(f"| {reading} | {[m + 1 for m in fit.modes]} | {', '.join(fit.names)} | {fit.rms * 1e3:.3f} | "
                     f"{fit.rms_linear * 1e3:.3f} | {fit.noise_std * 1e3:.3f} | {fit.admissible['summary']} |")
    lines.append("\nOrder selection (compression reading; fits without the prior):\n")
    lines.append("| modes | terms | k | RMS (mm) | AICc | BIC | LOO RMS (mm) | determined | admissible | chosen |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|")
    for r in fits["compression"].order:
        loo = "-" if r.get("loo_rms_mm") is None else f"{r['loo_rms_mm']:.3f}"
        lines.append(f"| {r['modes']} | {', '.join(r['terms']) or 'linear'} | {r['k']} | {r['rms_mm']:.3f} | "
                     f"{r['aicc']:.2f} | {r['bic']:.2f} | {loo} | {r['determined']} | {r['admissible']} | "
                     f"{r['chosen']} |")
    return lines


def run(ctx):
    import matplotlib.pyplot as plt

    gear_lin, wing_lin, notes = _linear_models(ctx)
    cases = {
        "landing_gear": (gear_lin, identification.landing_gear_table_test(), "wheel:z", "landing_gear_rom"),
        "composite_wing": (wing_lin, identification.wing_table_test(), "tip:z", "wing_rom"),
    }
    out, lines = {}, []
    wing_notes = []
    for name, (lin, test, dof, key) in cases.items():
        structured = None
        if name == "composite_wing":
            structured, fits, caught = identification.identify_wing(lin, test, quick=ctx.quick)  # comparison
            t0 = time.perf_counter()
            adm, adm_check = identification.identify_wing_admissible(lin, test, quick=ctx.quick)
            ctx.log(f"composite_wing: admissible Table 3 fit {time.perf_counter() - t0:.1f} s; monotone 0-"
                    f"{ADMISSIBLE_LOAD_FACTOR:g} g along {list(adm_check['paths'])}: {adm_check['monotone']}")
            caught = list(caught) + list(adm.warnings)
            main = _admissible_view(adm)
            rms, fitted = adm.rms, adm.model
            parameterisation = (
                f"admissible potential (identification.fit_static_admissible): modes {[m + 1 for m in adm.modes]}, "
                f"{', '.join(adm.names)}; tangent positive definite within +-{ADMISSIBLE_LOAD_FACTOR:g} g "
                f"({adm.admissible['load_range_n'][1]:.0f} N, both directions)"
            )
            fits = dict(fits, cascade=SimpleNamespace(model=structured.model, rms=structured.rms))
        else:
            fits, caught = identification.fit_published(lin, test, quick=ctx.quick)
            main = fits["general"]
            rms, fitted = main.rms, main.model
            parameterisation = "general (papers'), all modes"
        ctx.log(f"{name}: RMS {rms * 1e3:.3f} mm ({fitted.n_modes} modes, {parameterisation}), linear ROM "
                f"{main.rms_linear * 1e3:.3f} mm" + "".join(f", {k} {f.rms * 1e3:.3f} mm" for k, f in fits.items()
                                                         if f is not main))
        model = fitted.with_meta(label=f"{name} nonlinear ROM identified from {test.label}; linear part: "
                                       f"{notes[name]}")
        ctx.artifacts[key] = model
        rom.save_model(ctx.out / f"{name}_nonlinear_rom.json", model, overwrite=True)
        if "conservative" in fits:
            ctx.artifacts[key + "_conservative"] = fits["conservative"].model
            rom.save_model(ctx.out / f"{name}_nonlinear_rom_conservative.json", fits["conservative"].model,
                           overwrite=True)
        shown = ("conservative", "mode1") if structured is None else ("cascade", "general", "mode1")
        tags = {"general": " (all terms, weak prior)", "cascade": " (monotone cascade, the earlier wing ROM)"}
        extra = {f"{k}{tags.get(k, '')} (RMS {f.rms * 1e3:.2f} mm)": f for k, f in fits.items() if k in shown}
        fig = identification.plot_static_fit(
            main, dof=dof, extra=extra,
            title=f"{name.replace('_', ' ')}: {test.label}\nlinear part: {notes[name]}")
        save_figure(fig, ctx.out / f"{name}_static_fit.png", overwrite=True)
        plt.close(fig)
        idf = main.identifiability
        best_line = identification.best_linear_rms(test)
        out[name] = {
            "static_rms_mm": rms * 1e3,
            "static_rms_mm_linear_rom": main.rms_linear * 1e3,
            "static_rms_mm_best_line": best_line * 1e3,
            "static_rms_target_mm": TARGET_MM[name],
            "static_parameterisation": parameterisation,
            "static_identifiability": {"rank": idf["rank"], "n_params": idf["n_params"],
                                       "n_data": idf["n_data"], "condition_number": idf["condition_number"]},
            "static_linear_source": notes[name],
        }
        if structured is not None:
            out[name]["static_structure"] = structured.summary()  # the monotone cascade (comparison)
            out[name]["static_rms_mm_cascade"] = structured.rms * 1e3
            casc_check = identification.wing_monotone_check(structured.model)
            out[name]["static_admissible"] = _wing_admissible_summary(adm, adm_check, casc_check, model)
            wing_notes.append(_wing_admissible_note(adm, adm_check, casc_check, structured))
            out[name]["torsion"], torsion_text = _wing_torsion(ctx, model)
            wing_notes.append(torsion_text)
            ok, mono, y_max = identification.unique_equilibrium_check(structured.model, test)
            out[name]["static_structure"]["equilibria_to_3x_test_load"] = {
                "converged": ok, "tip_increases_up_to_x_test_load": mono, "tip_there_mm": y_max * 1e3}
            wing_notes.append(_wing_note(structured, model, ok, mono, y_max))
            if "general" in fits:
                ok_g, mono_g, _ = identification.unique_equilibrium_check(fits["general"].model, test)
                out[name]["static_rms_mm_general_all_terms"] = fits["general"].rms * 1e3
                wing_notes.append(f"Unstructured comparison (all 120 coefficients, weak prior): RMS "
                                  f"{fits['general'].rms * 1e3:.3f} mm; equilibria to 3x the test load converged "
                                  f"{ok_g}, tip grows up to {mono_g:.2f}x the test load; not used in flight.")
        for k in ("conservative", "direct", "mode1"):
            if k in fits:
                out[name][f"static_rms_mm_{k}"] = fits[k].rms * 1e3
        cells = " | ".join(
            f"{fits[k].rms * 1e3:.3f}" if k in fits else "-" for k in ("conservative", "direct", "mode1")
        )
        lines.append(
            f"| {name} | {model.n_modes} | {rms * 1e3:.3f} | {cells} | {main.rms_linear * 1e3:.2f} | "
            f"{best_line * 1e3:.2f} | <= {TARGET_MM[name]} (paper-like linear {PUBLISHED_LINEAR_MM[name]}) | "
            f"{idf['rank']} of {idf['n_params']} |"
        )
        if caught:
            ctx.log(f"{name}: {len(caught)} identifiability/solver warning(s), first: {caught[0][:160]}")
    table2_lines = []
    try:
        t0 = time.perf_counter()
        table2 = identification.identify_gear_table2(rom.gear_vertical_basis(gear_lin), quick=ctx.quick)
        for reading, fit in table2.items():
            key = "landing_gear_table2_rom" + ("" if reading == "compression" else f"_{reading}")
            ctx.artifacts[key] = fit.model
            rom.save_model(ctx.out / f"landing_gear_table2_{reading}_rom.json", fit.model, overwrite=True)
            ctx.log(f"landing_gear: Table 2 ({reading}) admissible ROM: modes {[m + 1 for m in fit.modes]}, "
                    f"{', '.join(fit.names)}, RMS {fit.rms * 1e3:.3f} mm; {fit.admissible['summary']}")
        ctx.log(f"landing_gear: admissible Table 2 fits {time.perf_counter() - t0:.1f} s")
        out["landing_gear"]["table2_admissible"] = {r: _table2_summary(f) for r, f in table2.items()}
        out["landing_gear"]["table2_reading_drop"] = "compression"
        table2_lines = _table2_lines(table2)
    except Exception as exc:  # noqa: BLE001 - reported; the drop stage then falls back and says so
        ctx.log(f"landing_gear: admissible Table 2 fit failed: {type(exc).__name__}: {exc}")
        table2_lines = [f"\n*Admissible Table 2 fit failed*: {type(exc).__name__}: {exc}\n"]
    recovery = []
    gear_art = _article(ctx, "landing_gear_article", "landing_gear_article")
    held_lines = _held_out(ctx, gear_art, out["landing_gear"])
    if gear_art is not None and ctx.quick:
        recovery.append("recovery check on the landing-gear article's virtual static test: full run only")
    elif gear_art is not None:
        try:
            fit, rel = identification.gear_recovery_check(gear_art, n_steps=3 if ctx.quick else 5)
            out["landing_gear"]["static_recovery_rel_error"] = rel
            recovery.append(
                f"landing-gear article (synthetic), ramps to +-1 kN along wheel:z, +-300 N along "
                f"wheel:y and both combined (4 diagonals), modes {[m + 1 for m in fit.model.meta['identification']['static']['modes']]} "
                f"({fit.model.n_modes} of 4; the others have no wheel motion), general form: max relative "
                f"displacement error {100 * rel:.3g} % (largest error / largest displacement, per DOF; target < 1 %); linear ROM RMS "
                f"{fit.rms_linear * 1e3:.3g} mm, identified {fit.rms * 1e3:.3g} mm"
            )
        except Exception as exc:  # noqa: BLE001 - reported, the stage goes on
            recovery.append(f"landing-gear article recovery check failed: {type(exc).__name__}: {exc}")
    wing_art = _article(ctx, "wing_article", "wing_article")
    if wing_art is not None and ctx.quick:
        recovery.append("recovery check on the wing article's virtual static test: full run only "
                        "(tests/test_static_id_recovery.py runs it by default)")
    elif wing_art is not None:
        try:
            started = time.perf_counter()
            # the flight-basis comparison (modes 1-4: ~7 % on this test) would add ~10 s of compilation;
            # tests/test_static_id_recovery.py (slow) keeps it
            fit, rel, flight_basis = identification.wing_recovery_check(wing_art, compare_flight_basis=False)
            ctx.log(f"composite_wing: article recovery check {100 * rel:.3g} % (target < 1 %), "
                    f"{time.perf_counter() - started:.1f} s")
            out["composite_wing"]["static_recovery_rel_error"] = rel
            idf = fit.identifiability
            text = (f"composite-wing article (synthetic), ramps (5 steps, both signs) of the Table 3 distribution "
                    f"to +-1080 N, of 900 N on area6 alone and on area4 alone; tip:z and area1..6:z measured; "
                    f"modes {[m + 1 for m in fit.model.meta['identification']['static']['modes']]} of the "
                    f"article's first {WING_RECOVERY_MODES} (flap bending 1-3; the others have no z motion), "
                    f"general form ({idf['rank']} of {idf['n_params']} coefficients determined): max relative "
                    f"displacement error {100 * rel:.3g} % (largest error / largest displacement, per DOF; "
                    f"target < 1 %); linear ROM RMS {fit.rms_linear * 1e3:.3g} mm, identified "
                    f"{fit.rms * 1e3:.3g} mm, tip deflection up to "
                    f"{1e3 * np.max(np.abs(fit.test.displacements['tip:z'])):.0f} mm")
            if flight_basis is not None:
                out["composite_wing"]["static_recovery_rel_error_flight_modes"] = flight_basis["rel_error"]
                text += (f". The flight ROM's basis (modes 1-{WING_MODES}, of which {flight_basis['modes']} "
                         f"bend flapwise) reaches only {100 * flight_basis['rel_error']:.3g} % on the same test: "
                         "two flap modes cannot hold the static deflection (modal truncation, not the "
                         "polynomial order or the optimiser)")
            else:
                text += (f". The flight ROM's basis (modes 1-{WING_MODES}: flap bending 1-2 only) cannot hold this "
                         "static deflection: modal truncation (not the polynomial order or the optimiser) leaves it "
                         "above 1 % (measured 7.3 % on this test, 1.8 % on the Table 3 distribution + area6 alone: "
                         "tests/test_static_id_recovery.py, slow)")
            recovery.append(text)
        except Exception as exc:  # noqa: BLE001 - reported, the stage goes on
            recovery.append(f"composite-wing article recovery check failed: {type(exc).__name__}: {exc}")
    ctx.report.append(
        "\n## Static identification (seed 000 Table 2, seed 001 Table 3)\n\n"
        "Output-error fit (implicit-differentiated Newton equilibria, Levenberg-Marquardt) of the quadratic and "
        "cubic modal stiffness to the published tables; linear part fixed from the modal stage. The delivered "
        "ROMs use the papers' general form (the wing's with a structural prior, see below); the potential "
        "(energy-conserving) form, the papers' direct form (q = phi^+ x) and mode 1 alone are shown beside them "
        "(full run only). One measured "
        "point and one load direction determine only a few coefficient combinations (rank column); a small prior "
        "toward zero fixes the rest. Linear sources: "
        + "; ".join(f"{k}: {v}" for k, v in notes.items()) + ".\n\n"
        "| structure | modes | RMS, delivered ROM [mm] | potential form [mm] | direct form [mm] | mode 1 only [mm] | "
        "linear ROM [mm] | best straight line [mm] | target | rank |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n" + "\n".join(lines) + "\n"
        + ("".join(f"\n- {r}" for r in recovery) + "\n" if recovery else "")
        + ("".join(f"\n- {r}" for r in wing_notes) + "\n" if wing_notes else "")
        + "\n".join(table2_lines) + "\n"
        + "\n".join(held_lines) + "\n"
    )
    return out


HELD_OUT = dict(n_steps=5, n_samples=48)  # the held-out static check's size (full run)


def _held_out(ctx, art, gear_out) -> list:
    """Out-of-sample checks of the gear (``landing_gear.held_out``): a ROM identified on some load paths of the
    virtual article's static test predicting a held-out path (:func:`identification.held_out_check`), and the
    article's modes 5-20 against Table 1 (the article is calibrated to modes 1-4 only)."""
    if art is None:
        return ["\n*Held-out checks*: no virtual gear article; skipped.\n"]
    held, lines = {}, ["\n### Landing gear: out-of-sample checks (`landing_gear.held_out`)\n"]
    if ctx.quick:  # its compilation (article static tests, fit, posterior solves) is minutes on 2 cores
        held["static_path"] = "full run only (tests/test_held_out.py runs it)"
        held["drop"] = ("full run only (minutes of compilation: article static tests, fit, batched and full-order "
                        "drops; tests/test_held_out.py runs it)")
        lines.append("- held-out load path of the article's static test: full run only.")
        lines.append("- held-out drop check (ROM from part of the article's static test flies the drops): full run only.")
    else:
        lines.append(_held_out_static(ctx, art, held))
        lines.append(_held_out_drop(ctx, art, held))
    try:
        f_pub = np.asarray(rom.seed_data("landing_gear")["modal_test"]["frequency_hz"], float)
        f_art = np.asarray(art.frequencies_hz(len(f_pub)))
        err = 100 * (f_art[4:] / f_pub[4:] - 1)
        held["article_modes_5_20"] = {
            "what": ("out-of-sample check of the virtual article (calibrated to Table 1 modes 1-4 only): its modes "
                     f"5-{len(f_pub)} against Table 1 by mode number"),
            "frequency_error_pct": np.round(err, 2).tolist(),
            "max_abs_error_pct": float(np.max(np.abs(err))),
        }
        lines.append(f"- {held['article_modes_5_20']['what']}: errors "
                     f"{', '.join(f'{e:+.1f}' for e in err)} % (largest {np.max(np.abs(err)):.1f} %). The one-leg "
                     "beam cannot hold the paired modes of the two-legged bow, so beyond mode 4 the article does "
                     "not predict Table 1: this is the article's out-of-sample error, not a calibration residual.")
    except Exception as exc:  # noqa: BLE001
        lines.append(f"- article modes 5-20 check failed: {type(exc).__name__}: {exc}")
    gear_out["held_out"] = held
    return lines


def _held_out_static(ctx, art, held) -> str:
    """:func:`identification.held_out_check` on the gear article (full run); its result in ``held["static_path"]``,
    returns the report line."""
    try:
        t0 = time.perf_counter()
        # one mode: with up to two (AICc) no posterior draw of the held-out fit solved the path (2026-12-17)
        r = identification.held_out_check(art, **HELD_OUT, max_modes=1)
        ctx.log(f"landing_gear: held-out static check {time.perf_counter() - t0:.1f} s: within interval "
                f"{r['within_interval']}, RMS {r['rms_held_out_mm']:.3f} mm")
        held["static_path"] = r
        return (
            f"- {r['what']}. ROM: modes {r['modes']}, {', '.join(r['terms'])}; RMS on the training paths "
            f"{r['rms_train_mm']:.3f} mm (its fitting data), on the held-out path {r['rms_held_out_mm']:.3f} mm "
            f"(linear ROM {r['rms_held_out_mm_linear_rom']:.3f} mm; displacements up to "
            f"{r['largest_held_out_displacement_mm']:.1f} mm); article inside the ROM's {100 * r['level']:.0f} % "
            f"predictive band at {100 * r['fraction_inside_predictive']:.0f} % of the held-out points "
            f"(credible band of the mean: {100 * r['fraction_inside_credible']:.0f} %); largest error "
            f"{r['max_abs_error_mm']:.3f} mm against a half-width of {r['predictive_half_width_mm_there']:.3f} mm "
            f"there. Within its own interval: **{r['within_interval']}**.")
    except Exception as exc:  # noqa: BLE001 - reported, the stage goes on
        ctx.log(f"landing_gear: held-out static check failed: {type(exc).__name__}: {exc}")
        return f"- held-out static check failed: {type(exc).__name__}: {exc}"


HELD_OUT_DROP: dict[str, Any] = dict(n_steps=4, n_samples=32)  # the held-out drop check's size (full run)
HELD_OUT_DROP_DESIGN = "R4 bracketing"  # held_out_drop_check's default design (its docstring's History)


def _held_out_drop(ctx, art, held) -> str:
    """:func:`identification.held_out_drop_check` on the gear article (full run): ``held["drop"]`` and the report
    line (what is compared against what: the ROM's interval against the article's own full-order drop)."""
    try:
        t0 = time.perf_counter()
        r = identification.held_out_drop_check(art, **HELD_OUT_DROP)
        ctx.log(f"landing_gear: held-out drop check {time.perf_counter() - t0:.1f} s: within interval "
                f"{r['within_interval']}")
        r["design"] = HELD_OUT_DROP_DESIGN
        held["drop"] = r
        cells = []
        for name, c in r["cases"].items():
            f, d = c["peak_tire_force_n"], c["max_deflection_mm"]
            cells.append(
                f"{name}: peak tire force article {f['article_full_order']:.0f} N, ROM {f['rom_map']:.0f} N "
                f"({f['rel_error_map_pct']:+.1f} %), interval [{f['ci'][0]:.0f}, {f['ci'][1]:.0f}] "
                f"({'covered' if f['covered'] else 'MISSED'}); max deflection article {d['article_full_order']:.1f} "
                f"mm, ROM {d['rom_map']:.1f} mm ({d['rel_error_map_pct']:+.1f} %), interval [{d['ci'][0]:.1f}, "
                f"{d['ci'][1]:.1f}] ({'covered' if d['covered'] else 'MISSED'}); validity {c['validity'].get('verdict')}"
                if f["ci"] and d["ci"] else f"{name}: no interval")
        disc, br, margin = r["discrepancy"], r["held_out_bracket"], r["closest_margin"]
        design = (f"Design {r['design']}: the training lines "
                  + (f"bracket the held-out line (nearest {br['below_deg']:+.1f} / {br['above_deg']:+.1f} deg from it in "
                     "the wheel's y-z load plane), so the drops are predicted by interpolation in load direction, not "
                     "extrapolation" if br["bracketed"] else "do not bracket the held-out line (extrapolation in "
                     "load direction)") + ". ")
        leaves = [n for n, c in r["cases"].items() if not c["validity"].get("usable", True)]
        return (f"- {design}{r['what']}. ROM: modes {r['modes']}, {', '.join(r['terms'])} (AICc on the training paths); "
                f"static RMS on the training paths {r['rms_train_mm']:.2f} mm (its fitting data), on the held-out "
                f"path {r['rms_held_out_static_mm']:.2f} mm (displacements up to "
                f"{r['largest_held_out_displacement_mm']:.0f} mm). Interval: {r['interval']}"
                + (f" (discrepancy s = {100 * disc['relative_std']:.1f} %, "
                   + ("leave one training path out: refitted on the other paths, the log secant-compliance error on "
                      f"the left-out path's drop-range steps; the training-residual s would be "
                      f"{100 * disc['training_residual_relative_std']:.1f} %)"
                      if disc.get("method") == "leave_one_path_out" else "from the training residuals)")
                   if disc else "")
                + ". " + "; ".join(cells) + f". Within its own interval: **{r['within_interval']}** "
                f"({r['n_covered'][r['discrepancy_method'] or 'posterior_only']} of {r['n_checked']} covered"
                + (f"; closest: {margin['case']}'s {margin['quantity']}, {margin['margin_rel_pct']:+.3f} % of the "
                   "article's value from the interval's end; with 32 draws the ends move with the draw seed, see "
                   "identification.held_out_drop_check's History" if margin else "") + ")"
                + (f"; the MAP drops of {', '.join(leaves)} leave the modal range where the fit proved the tangent "
                   "positive definite (validity 'invalid')" if leaves else "")
                + ("." if r["within_interval"] else
                   " (a miss is the ROM's model-form error on the held-out load direction: the admissible "
                   "potential cannot follow the article's direction-dependent nonlinearity, which its training "
                   "residual already shows; see identification.held_out_drop_check)."))
    except Exception as exc:  # noqa: BLE001 - reported, the stage goes on
        ctx.log(f"landing_gear: held-out drop check failed: {type(exc).__name__}: {exc}")
        held["drop"] = f"failed: {type(exc).__name__}: {exc}"
        return f"- held-out drop check failed: {type(exc).__name__}: {exc}"
