"""Reproduce stage: the paper's three drop cases (seed 000 section 4, Table 4) with the gear ROM."""

from __future__ import annotations

import json
import warnings

TITLE = "Landing-gear drop impact: cases A, B, C (seed 000 Table 4)"


def _article(ctx):
    art = ctx.artifacts.get("landing_gear_article")
    if art is not None:
        return art
    from rom.articles import landing_gear_article

    try:
        return landing_gear_article()
    except Exception as exc:  # noqa: BLE001 -- the comparison is optional; the drop still runs
        ctx.log(f"drop: no virtual article ({type(exc).__name__}: {exc})")
        return None


def _with_participation(ctx, model, article):
    from rom._drop import participation_from_article

    if "participation_z" not in model.meta and article is not None:
        try:
            model = model.with_meta(**participation_from_article(article, model))
        except Exception as exc:  # noqa: BLE001
            ctx.log(f"drop: participation from the article failed ({exc}); massless-gear approximation")
    return model


def _article_rom(ctx, article):
    from rom._drop import participation_from_article
    from rom._drop_full import article_drop_rom

    model = article_drop_rom(article, nonlinear=not ctx.quick, use_step=False)
    return model.with_meta(**participation_from_article(article, model))


N_POSTERIOR_SAMPLES = {True: 24, False: 128}  # --quick / full run


def run(ctx) -> dict:
    import rom
    import rom._files
    from rom._drop import PAPER_ERRORS_PCT, drop_summary
    from rom._drop_plots import save_drop_figures

    out_dir = ctx.out / "drop"
    out_dir.mkdir(parents=True, exist_ok=True)
    article = _article(ctx)
    # Second order from touchdown: at 0.1 ms the peaks are within about 1e-6 of the dt -> 0 limit.
    settings = (rom.DropSettings(duration=0.25, dt=2e-4, save_every=5) if ctx.quick
                else rom.DropSettings(duration=0.5, dt=1e-4, save_every=5))
    cases = {k: rom.PAPER_DROP_CASES[k] for k in "ABC"}
    model = ctx.artifacts.get("landing_gear_table2_rom")
    source, source_note = "table2", ("ROM identified from Table 2 (compression reading, admissible potential fit) "
                                     "and the modal identification (linear part: the virtual modal test of the "
                                     "synthetic stand-in article; the papers publish no mode shapes)")
    fallback_reason = None
    if model is None:
        fallback_reason = "no Table 2 ROM from the static stage"
    validity = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if model is not None:
            model = _with_participation(ctx, model, article)
            res = rom.drop_test(model, cases, settings=settings, check=False)
            validity = {n: rom.drop_validity(model, res[n], float(cases[n].attitude_deg)) for n in cases}
            bad = [n for n, v in validity.items() if not v["usable"]]
            if bad:
                fallback_reason = (f"the Table 2 ROM is not valid in case(s) {bad}: "
                                   + "; ".join(" ".join(validity[n]["messages"]) for n in bad))
        if fallback_reason is not None:
            ctx.log(f"drop: falling back: {fallback_reason}")
            if article is not None:
                model = _article_rom(ctx, article)
                source = "article-drop-range-rom"
                source_note = (f"ROM of the virtual article ({model.meta.get('kind', 'modes')}; synthetic stand-in; "
                               f"fallback because {fallback_reason})")
            else:
                model = rom.synthetic_gear_rom()
                source = "synthetic-stand-in"
                source_note = (
                    f"synthetic stand-in gear ROM (rom.synthetic_gear_rom; fallback because {fallback_reason})"
                )
            caught.clear()
            res = rom.drop_test(model, cases, settings=settings, check=False)
            validity = {n: rom.drop_validity(model, res[n], float(cases[n].attitude_deg)) for n in cases}
    assert model is not None  # the Table 2 ROM or a fallback
    notes = sorted({str(w.message) for w in caught})
    for n in notes:
        ctx.log(f"drop: {n[:300]}")

    intervals = {}
    if source == "table2":
        import identification

        try:
            intervals = identification.drop_posterior_intervals(model, cases, settings,
                                                                n_samples=N_POSTERIOR_SAMPLES[bool(ctx.quick)])
        except Exception as exc:  # noqa: BLE001 - reported; the MAP results still count
            ctx.log(f"drop: posterior propagation failed: {type(exc).__name__}: {exc}")

    # the other reading of Table 2, flown for the report (its validity says where it stands)
    other = {}
    ext = ctx.artifacts.get("landing_gear_table2_rom_extension")
    if ext is not None:
        ext = _with_participation(ctx, ext, article)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r_ext = rom.drop_test(ext, cases, settings=settings, check=False)
        for n in cases:
            s_ext = drop_summary(r_ext[n], cases[n])
            v_ext = rom.drop_validity(ext, r_ext[n], float(cases[n].attitude_deg))
            other[n] = {"peak_tire_force_n": s_ext["peak_tire_force_n"],
                        "peak_acceleration_g": s_ext["peak_acceleration_g"],
                        "max_deflection_mm": s_ext["max_deflection_mm"], "validity": v_ext["verdict"]}

    # Reduction-consistency check (two of our own models): the article's drop-range ROM against the
    # full-order FE article.  It says how well the reduction reproduces the article, nothing about a test.
    comparison = {}
    compare_note = ""
    if article is not None and ctx.quick:
        compare_note = "reduction-consistency check skipped in --quick (runs in the full job)"
        ctx.log(f"drop: {compare_note}")
    elif article is not None:
        from rom._drop_full import compare_with_full_order

        try:
            art_model = model if source == "article-drop-range-rom" else _article_rom(ctx, article)
            comparison = compare_with_full_order(article, art_model, cases, quick=True)
        except Exception as exc:  # noqa: BLE001 -- reported, the ROM results still count
            ctx.log(f"drop: reduction-consistency check failed: {type(exc).__name__}: {exc}")
            comparison = {}

    # the ROM that flew, as a modal-rom/1 file (its posterior, participation and validity in it)
    rom_file = ctx.out / "landing_gear_drop_rom.json"
    rom.save_model(rom_file, model.with_meta(label=f"landing-gear ROM flown by the drop stage "
                                                   f"(landing_gear.drop.source = {source}): {source_note}"),
                   overwrite=True)
    summary, table = {"source": source, "source_description": source_note, "model_file": rom_file.name}, []
    for name, case in cases.items():
        s = drop_summary(res[name], case)
        cmp_ = comparison.get(name)
        err = None
        if cmp_ is not None:
            err = max(cmp_["peak_acceleration_error_pct"], cmp_["peak_tire_force_error_pct"])
        entry = {
            "peak_acceleration_g": s["peak_acceleration_g"],
            "peak_acceleration_g_accelerometer": s["peak_load_factor"],
            "peak_tire_force_n": s["peak_tire_force_n"],
            "max_deflection_mm": s["max_deflection_mm"],
            "rom_vs_full_order_error_pct": err,
            "energy_balance_error_pct": s["energy_balance_error_pct"],
            "validity": validity[name],
            "mass_share": float(case.mass_share),
        }
        iv = intervals.get(name)
        if iv:
            for key in ("peak_tire_force_n", "peak_acceleration_g", "max_deflection_mm"):
                entry[f"{key}_ci95"] = iv[key]["ci"]
                entry[f"{key}_ci95_share_test_scatter"] = iv[key].get("share_test_scatter")
                entry[f"{key}_ci95_share_prior"] = iv[key].get("share_prior")
            entry["ci95_failed_samples"] = iv["n_failed"]
        if other:
            entry["table2_extension_reading"] = other[name]
        summary[name] = entry
        table.append((name, s, entry))
    if intervals:
        summary["posterior_samples"] = {"n_samples": intervals["n_samples"], "n_admissible": intervals["n_admissible"]}
    summary["reduction_consistency_check"] = {
        "what": "ROM of the virtual article vs the full-order FE article (two of our own models)",
        "max_error_pct": {
            n: (
                None
                if comparison.get(n) is None
                else max(comparison[n]["peak_acceleration_error_pct"], comparison[n]["peak_tire_force_error_pct"])
            )
            for n in cases
        },
        "note": compare_note,
    }
    refs = {n: c["full"] for n, c in comparison.items()} if (comparison and source != "table2") else None
    save_drop_figures(res, out_dir, overwrite=True, references=refs,
                      reference_label="full-order virtual article (stand-in)",
                      tag="stand-in" if (model.meta.get("stand_in") or source != "table2") else "")
    detail = {n: drop_summary(res[n], cases[n], histories=False) for n in cases}
    for n, c in comparison.items():
        detail[n]["reduction_consistency_check"] = {k: v for k, v in c.items() if k not in ("rom", "full")}
    for n in cases:
        detail[n]["validity"] = validity[n]
    rom._files.atomic_write_text(out_dir / "drop_results.json",
                          json.dumps({"model_source": source, "model_description": source_note, "warnings": notes,
                                      "cases": detail, "posterior_intervals": intervals}, indent=1, default=str) + "\n",
                          overwrite=True)

    lines = [
        f"\n## {TITLE}\n",
        (
            f"Model (`landing_gear.drop.source` = `{source}`): {source_note}. Tire: Table 3. Rig: vertical guide, the "
            "share `mass_share` of the Table 4 equivalent mass on the modelled leg (below), ROM "
            "carried by the mass (base excitation through modal participation from the virtual article), wheel "
            f"mass/inertia at the wheel junction. dt = {settings.dt:g} s, {settings.duration:g} s from touchdown. "
            "Intervals: central 95 % of the drops flown by posterior samples of the Table 2 identification "
            "(one batched drop per case); the shares say how much of each interval's variance comes from the "
            "test scatter (the residual of Table 2 about the fit) and how much from the stated prior. "
            "Accelerations: kinematic (free fall = -1 g) and as an accelerometer on the mass reads them (+1 g).\n"
        ),
        (
            "| case | mass kg / h m / AOA deg | peak accel (g) [95 %] | accelerometer (g) | peak tire force (N) [95 %] | "
            "max deflection (mm) [95 %] | interval share: test scatter / prior | validity | energy balance error (%) |"
        ),
        "|---|---|---|---|---|---|---|---|---|",
    ]

    def ci(entry, key, fmt):
        v = entry.get(f"{key}_ci95")
        return "" if not v else f" [{v[0]:{fmt}}, {v[1]:{fmt}}]"

    for name, s, entry in table:
        c = cases[name]
        sh = entry.get("peak_tire_force_n_ci95_share_test_scatter")
        share = "-" if sh is None else f"{100 * sh:.0f} % / {100 * (1 - sh):.0f} %"
        v = entry["validity"]
        ratio = v["max_modal_amplitude_ratio"]
        vtxt = (
            f"{v['verdict']} (modal amplitude {ratio if isinstance(ratio, str) else f'{ratio:.2g}'}x the tested range)"
            if ratio is not None
            else v["verdict"]
        )
        lines.append(
            f"| {name} | {float(c.mass):g} / {float(c.height):g} / {float(c.attitude_deg):g} | "
            f"{s['peak_acceleration_g']:.3f}{ci(entry, 'peak_acceleration_g', '.3f')} | {s['peak_load_factor']:.3f} | "
            f"{s['peak_tire_force_n']:.0f}{ci(entry, 'peak_tire_force_n', '.0f')} | "
            f"{s['max_deflection_mm']:.1f}{ci(entry, 'max_deflection_mm', '.1f')} | {share} | {vtxt} | "
            f"{s['energy_balance_error_pct']:.2e} |"
        )
    if other:
        lines.append("\nThe extension reading of Table 2, flown the same way (MAP only): "
                     + "; ".join(f"{n}: {o['peak_tire_force_n']:.0f} N, {o['peak_acceleration_g']:.2f} g, "
                                 f"{o['max_deflection_mm']:.1f} mm ({o['validity']})" for n, o in other.items()) + ".")
    lines.append(f"\nThe ROM that flew is saved as `{rom_file.name}` (modal-rom/1; `landing_gear.drop.model_file`). "
                 "Rig: each Table 4 case carries `mass_share` = "
                 f"{float(cases['A'].mass_share):g} of the equivalent mass on the modelled leg and wheel (a symmetric "
                 "bow landing on two wheels, rom.PAPER_MASS_SHARE); forces are per wheel. Case C: the attitude's "
                 "out-of-plane share of the ground load (sin 12 deg) is left out (the ROM keeps the in-plane modes "
                 "Table 2 identifies).")
    lines.append("\nWhat these numbers are compared against: nothing measured -- the paper's drop recordings are not "
                 "published. The paper reports its own simulation-vs-test errors (max "
                 + " / ".join(f"{PAPER_ERRORS_PCT[n]:.2f} %" for n in cases) + " for A / B / C); no number of ours is "
                 "a counterpart of those.")
    cc = summary["reduction_consistency_check"]["max_error_pct"]
    lines.append(
        "\n*Reduction-consistency check* (two of our own models: the virtual article's drop-range ROM vs the "
        "full-order FE article, not a test): "
        + (compare_note or "; ".join(f"{n}: {v:.2f} %" if v is not None else f"{n}: n/a" for n, v in cc.items()))
        + "."
    )
    if notes:
        lines.append("\nWarnings: " + " ".join(f"- {n[:400]}" for n in notes))
    ctx.report.append("\n".join(lines) + "\n")
    ctx.artifacts["drop_results"] = res
    ctx.artifacts["drop_model"] = model
    return {"landing_gear": {"drop": summary}}
