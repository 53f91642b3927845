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

Stand-in linear ROMs (the papers publish no mode shapes):

* landing gear: modes 1-4 of seed 000 Table 1 (34.09, 78.52, 84.0, 137.81 Hz)
  at ``wheel:z``/``wheel:y``.  The vertical static compliance at the wheel is
  the small-load slope of a cubic fit x(F) to Table 2 (0.02456 mm/N), split
  over the modes 95 % / 1 % / 0 % / 4 %; the lateral row is made up.
* wing: modes 1-4 of seed 001 Table 2 (30.03, 93.24, 104.23, 121.06 Hz) as
  first flap bending, in-plane bending, second flap bending, first torsion of
  a uniform Euler-Bernoulli cantilever; ``tip:z``, ``tip:ry``,
  ``area1:z``..``area6:z`` at the six equal span stations of Fig. 9; the load
  share of each area is proportional to the local chord (600 -> 270 mm); the
  scale makes the tip compliance equal the small-load slope of Table 3.
"""

from __future__ import annotations

import warnings

import numpy as np

TITLE = "Static identification: quadratic/cubic modal stiffness from Table 2 (gear) and Table 3 (wing)"

GEAR_DOFS = ("wheel:z", "wheel:y")
WING_AREAS = tuple(f"area{k}:z" for k in range(1, 7))
WING_DOFS = ("tip:z", "tip:ry") + WING_AREAS
TARGET_MM = {"landing_gear": 0.33, "composite_wing": 0.26}
PUBLISHED_LINEAR_MM = {"landing_gear": 0.43, "composite_wing": 2.9}
STAND_IN = "synthetic stand-in"


def _small_load_compliance(name: str) -> float:
    """Slope at zero load (m/N) of a cubic fit x = c1 F + c2 F^2 + c3 F^3 to the published table."""
    import rom

    d = rom.seed_data(name)["static_test"]
    f = np.asarray(d["load_n"], float)
    x = np.asarray(d["displacement_mm"], float) * 1e-3
    coef = np.linalg.lstsq(np.stack([f, f**2, f**3], 1), x, rcond=None)[0]
    return float(coef[0])


def landing_gear_stand_in(n_modes: int = 4):
    """STAND-IN linear ROM of the landing gear (see the module docstring)."""
    import rom

    f_hz = np.asarray(rom.seed_data("landing_gear")["modal_test"]["frequency_hz"][:4], float)
    omega = 2 * np.pi * f_hz
    share = np.array([0.95, 0.01, 0.0, 0.04])
    phi_z = -np.sqrt(share * _small_load_compliance("landing_gear")) * omega  # downward wheel motion
    phi_y = np.array([0.15, 1.0, 0.7, 0.1]) * np.abs(phi_z[0])
    phi = np.stack([phi_z, phi_y])[:, :n_modes]
    return rom.ModalROM(omega[:n_modes], np.full(n_modes, 0.02), phi, GEAR_DOFS,
                        meta={"source": f"{STAND_IN}: seed 000 Table 1 frequencies, wheel:z shape from the "
                                        "Table 2 small-load compliance (no published mode shapes)"})


def _cantilever_mode(beta, xi):
    sigma = (np.cosh(beta) - np.cos(beta)) / (np.sinh(beta) + np.sin(beta))
    return np.cosh(beta * xi) - np.cos(beta * xi) - sigma * (np.sinh(beta * xi) - np.sin(beta * xi))


def wing_load_distribution() -> dict:
    """STAND-IN share of the total load on each of the six areas (Fig. 9 of seed 001): proportional to chord."""
    xi = (np.arange(6) + 0.5) / 6
    chord = 0.600 + (0.270 - 0.600) * xi
    share = chord / chord.sum()
    return {d: float(s) for d, s in zip(WING_AREAS, share)}


def wing_stand_in(n_modes: int = 4):
    """STAND-IN linear ROM of the composite wing (see the module docstring)."""
    import rom

    f_hz = np.asarray(rom.seed_data("composite_wing")["modal_test"]["frequency_hz"][:4], float)
    omega = 2 * np.pi * f_hz
    xi = (np.arange(6) + 0.5) / 6
    bend1, bend2 = _cantilever_mode(1.8751, xi), _cantilever_mode(4.6941, xi)
    tip1, tip2 = _cantilever_mode(1.8751, 1.0), _cantilever_mode(4.6941, 1.0)
    # columns: flap 1, in-plane bending (no z), flap 2, torsion (twist at the tip, small z from chord offsets)
    z_areas = np.stack([bend1, np.zeros(6), bend2, 0.05 * np.sin(np.pi * xi / 2)], 1)
    z_tip = np.array([tip1, 0.0, tip2, 0.05])
    ry_tip = np.array([0.0, 0.0, 0.0, 1.0 / 0.2])  # torsion: ~5 rad per unit z at a 0.2 m chord offset
    share = np.array(list(wing_load_distribution().values()))
    compliance = float(np.sum(z_tip * (share @ z_areas) / omega**2))
    scale = np.sqrt(_small_load_compliance("composite_wing") / compliance)  # 1/sqrt(kg): mass normalisation
    phi = scale * np.vstack([z_tip, ry_tip, z_areas])
    return rom.ModalROM(omega[:n_modes], np.full(n_modes, 0.02), phi[:, :n_modes], WING_DOFS,
                        meta={"source": f"{STAND_IN}: seed 001 Table 2 frequencies, cantilever-beam shapes scaled "
                                        "to the Table 3 small-load tip compliance (no published mode shapes)"})


def landing_gear_table_test():
    """Seed 000 Table 2 as a StaticTest: downward (-z) load at the wheel junction, -z displacement."""
    import identification
    import rom

    d = rom.seed_data("landing_gear")["static_test"]
    f = np.asarray(d["load_n"], float)
    x = np.asarray(d["displacement_mm"], float) * 1e-3
    return identification.StaticTest({"wheel:z": -f}, {"wheel:z": -x}, total_load=f,
                                     label="seed 000 Table 2 (published static test, downward load)")


def wing_table_test():
    """Seed 001 Table 3: total load over the six areas (stand-in shares), +z tip displacement."""
    import identification
    import rom

    d = rom.seed_data("composite_wing")["static_test"]
    f = np.asarray(d["load_n"], float)
    x = np.asarray(d["displacement_mm"], float) * 1e-3
    return identification.StaticTest.from_distribution(
        f, wing_load_distribution(), {"tip:z": x},
        label="seed 001 Table 3 (published static test; six-area load shares are a stand-in)")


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
        gear = landing_gear_stand_in(4)
        notes["landing_gear"] = "stand-in ROM (Table 1 frequencies, Table 2 compliance)"
    wing = ctx.artifacts.get("wing_identified_linear")
    if wing is not None:
        wing = wing.linear()
        notes["composite_wing"] = "linear ROM identified by the modal-identification stage"
    else:
        art = _article(ctx, "wing_article", "wing_article")
        try:
            wing = art.modal_rom(4, list(WING_DOFS)) if art is not None else None
            notes["composite_wing"] = "exact modes of the virtual wing article (stand-in)"
        except Exception as exc:  # noqa: BLE001
            ctx.log(f"wing article unusable ({exc}); using the stand-in ROM")
            wing = None
    if wing is None:
        wing = wing_stand_in(4)
        notes["composite_wing"] = "stand-in ROM (Table 2 frequencies, beam shapes, Table 3 compliance)"
    return gear, wing, notes


def fit_published(model, test, regularisation=1e-6):
    """Output-error fits of a published table: all modes (regularised) and mode 1 alone; warnings collected."""
    import identification

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        full = identification.fit_static_output_error(model, test, regularisation=regularisation)
        one = identification.fit_static_output_error(model, test, modes=[0])
        direct = identification.fit_static_direct(model, test, regularisation=regularisation)
    return full, one, direct, [str(w.message) for w in caught]


def _recovery_check(ctx, art, model, dofs, load_dofs, scale):
    """Fit the article's own virtual static test (several load directions) and report the error."""
    import identification

    amps = np.linspace(-1.0, 1.0, 7 if ctx.quick else 9)
    amps = amps[amps != 0] * scale
    loads = {d: [] for d in load_dofs}
    for d in load_dofs:
        for dd in load_dofs:
            loads[dd].append(amps if dd == d else np.zeros_like(amps))
    loads = {d: np.concatenate(v) for d, v in loads.items()}
    y = art.static_test(loads)
    test = identification.StaticTest(loads, {d: y[d] for d in dofs}, label="virtual article static test (synthetic)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = identification.fit_static_output_error(model, test, regularisation=1e-8)
    meas = test.displacement_matrix()
    rel = float(np.max(np.abs(fit.predicted - meas)) / np.max(np.abs(meas)))
    return fit, rel


def run(ctx):
    import matplotlib.pyplot as plt

    import identification
    import rom

    gear_lin, wing_lin, notes = _linear_models(ctx)
    cases = {
        "landing_gear": (gear_lin, landing_gear_table_test(), "wheel:z", "landing_gear_rom"),
        "composite_wing": (wing_lin, wing_table_test(), "tip:z", "wing_rom"),
    }
    out, lines = {}, []
    for name, (lin, test, dof, key) in cases.items():
        full, one, direct, caught = fit_published(lin, test)
        ctx.log(f"{name}: RMS {full.rms * 1e3:.3f} mm ({full.model.n_modes} modes), mode 1 alone "
                f"{one.rms * 1e3:.3f} mm, direct {direct.rms * 1e3:.3f} mm, linear {full.rms_linear * 1e3:.3f} mm")
        model = full.model.with_meta(label=f"{name} nonlinear ROM identified from {test.label}; linear part: "
                                           f"{notes[name]}")
        ctx.artifacts[key] = model
        rom.save_model(ctx.out / f"{name}_nonlinear_rom.json", model, overwrite=True)
        fig = identification.plot_static_fit(
            full, dof=dof, extra={f"mode 1 only (RMS {one.rms * 1e3:.2f} mm)": one},
            title=f"{name.replace('_', ' ')}: {test.label}\nlinear part: {notes[name]}")
        rom.save_figure(fig, ctx.out / f"{name}_static_fit.png", overwrite=True)
        plt.close(fig)
        idf = full.identifiability
        out[name] = {
            "static_rms_mm": full.rms * 1e3,
            "static_rms_mm_mode1_only": one.rms * 1e3,
            "static_rms_mm_direct": direct.rms * 1e3,
            "static_rms_mm_linear_rom": full.rms_linear * 1e3,
            "static_rms_target_mm": TARGET_MM[name],
            "static_identifiability": {"rank": idf["rank"], "n_params": idf["n_params"],
                                       "n_data": idf["n_data"], "condition_number": idf["condition_number"]},
            "static_linear_source": notes[name],
        }
        lines.append(
            f"| {name} | {full.model.n_modes} | {full.rms * 1e3:.3f} | {one.rms * 1e3:.3f} | {direct.rms * 1e3:.3f} | "
            f"{full.rms_linear * 1e3:.2f} | <= {TARGET_MM[name]} (paper-like linear {PUBLISHED_LINEAR_MM[name]}) | "
            f"{idf['rank']} of {idf['n_params']} |"
        )
        if caught:
            ctx.log(f"{name}: {len(caught)} identifiability warning(s), first: {caught[0][:160]}")
    recovery = []
    gear_art = _article(ctx, "landing_gear_article", "landing_gear_article")
    if gear_art is not None and notes["landing_gear"].startswith("exact"):
        try:
            fit, rel = _recovery_check(ctx, gear_art, gear_lin, list(GEAR_DOFS), list(GEAR_DOFS), 1000.0)
            out["landing_gear"]["static_recovery_rel_error"] = rel
            recovery.append(f"landing-gear article, loads +-1 kN along wheel:z and wheel:y: max relative "
                            f"displacement error {100 * rel:.3g} % (target < 1 %)")
        except Exception as exc:  # noqa: BLE001 - reported, the stage goes on
            recovery.append(f"landing-gear article recovery check failed: {type(exc).__name__}: {exc}")
    ctx.report.append(
        "\n## Static identification (seed 000 Table 2, seed 001 Table 3)\n\n"
        "Output-error fit (implicit-differentiated Newton equilibria, Levenberg-Marquardt) of the quadratic and "
        "cubic modal stiffness to the published tables; linear part fixed from the modal stage. One measured "
        "point and one load direction determine only a few coefficient combinations (rank column); a small prior "
        "toward zero fixes the rest. Linear sources: "
        + "; ".join(f"{k}: {v}" for k, v in notes.items()) + ".\n\n"
        "| structure | modes | RMS [mm] | mode 1 only [mm] | direct form [mm] | linear ROM [mm] | target | rank |\n"
        "|---|---|---|---|---|---|---|---|\n" + "\n".join(lines) + "\n"
        + ("".join(f"\n- {r}" for r in recovery) + "\n" if recovery else "")
    )
    return out
