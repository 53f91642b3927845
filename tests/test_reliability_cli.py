"""Issue 22, items 1-9 of its "Why" list: each reproduced here (each failed on the code before the fix)."""

import json
import os
import warnings

import numpy as np
import pytest

import rom
from rom import sweep
from rom.cli import main

SDOF = {"scenario": "sdof-drop", "n": 40, "chunk_size": 20, "sampler": "sobol", "seed": 1,
        "distributions": {"mass": {"type": "normal", "cv": 0.05}, "height": {"type": "lognormal", "cv": 0.1}},
        "outputs": ["peak_load_n"]}


def _spec(tmp_path, spec, name="spec.json"):
    p = tmp_path / name
    p.write_text(json.dumps(spec))
    return str(p)


def _sweep(tmp_path, spec, out, *extra):
    return main(["sweep", _spec(tmp_path, spec), "--out", str(out), "--no-progress", *extra])


# -- 1. silent wrong numbers: a changed scenario setting never reuses old chunks ---------------------------------------
def test_changed_free_scenario_options_are_recomputed_and_overwrite_says_what_it_discards(tmp_path, capsys):
    spec = {"scenario": "free", "n": 4, "chunk_size": 4, "outputs": ["final_displacement"],
            "options": {"dt": 1e-3, "duration": 0.006},
            "distributions": {"amplitude": {"type": "normal", "cv": 0.1}}}
    out = tmp_path / "out"
    assert _sweep(tmp_path, spec, out) == 0
    short = dict(spec, options={"dt": 1e-3, "duration": 0.003})
    assert _sweep(tmp_path, short, out) == 2  # refused, not reused
    assert _sweep(tmp_path, short, out, "--overwrite") == 0
    text = capsys.readouterr().out
    assert "discarding 1 chunk file(s)" in text and "replacing" in text
    s = json.loads((out / "summary.json").read_text())
    assert s["chunks_run"] == 1 and s["chunks_resumed"] == 0
    assert _sweep(tmp_path, short, tmp_path / "fresh") == 0
    fresh = json.loads((tmp_path / "fresh" / "summary.json").read_text())
    assert s["statistics"]["final_displacement"]["mean"] == fresh["statistics"]["final_displacement"]["mean"]


def test_run_sweep_refuses_a_folder_made_by_another_scenario_configuration(tmp_path):
    model = sweep.default_free_model()
    base = sweep.FreeScenario.base(model)
    dists = {"amplitude": sweep.Normal(cv=0.1)}
    sweep.run_sweep(sweep.FreeScenario(model, dt=1e-3, duration=0.006), base, dists, 4, chunk_size=4,
                    out_dir=tmp_path, progress=False)
    with pytest.raises(FileExistsError, match="different settings"):
        sweep.run_sweep(sweep.FreeScenario(model, dt=1e-3, duration=0.003), base, dists, 4, chunk_size=4,
                        out_dir=tmp_path, progress=False)
    # the fingerprint covers closures too: the drop scenario's settings, the gust set-up
    from rom.sweep._runner import scenario_digest

    a = sweep.drop_scenario(None, "A", {"dt": 1e-3, "duration": 0.1})[0]
    b = sweep.drop_scenario(None, "A", {"dt": 1e-3, "duration": 0.2})[0]
    c = sweep.drop_scenario(None, "A", {"dt": 1e-3, "duration": 0.1})[0]
    assert scenario_digest(a) != scenario_digest(b) and scenario_digest(a) == scenario_digest(c)


# -- 2. a user's files are never replaced; all outputs are checked before computing --------------------------------------
def test_reproduce_and_sweep_never_replace_a_users_file(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "seed_rom.json").write_text("mine")
    assert main(["reproduce", "--out", str(out), "--only", "foundation"]) == 2
    assert (out / "seed_rom.json").read_text() == "mine" and sorted(os.listdir(out)) == ["seed_rom.json"]
    assert "not empty" in capsys.readouterr().err
    (out / "hist_peak_load_n.png").write_text("mine too")
    assert _sweep(tmp_path, SDOF, out) == 2
    assert (out / "hist_peak_load_n.png").read_text() == "mine too"
    assert not (out / "chunks").exists() and not (out / "summary.json").exists()  # refused before any case ran


def test_output_set_replaces_an_earlier_file_only_when_told(tmp_path):
    from rom._files import OutputSet

    (tmp_path / "a.json").write_text("old")
    with pytest.raises(FileExistsError):
        with OutputSet([tmp_path]):
            rom._files.atomic_write_text(tmp_path / "a.json", "new", overwrite=True)  # the caller's flag is not enough
    assert (tmp_path / "a.json").read_text() == "old"
    with OutputSet([tmp_path], overwrite=True, manifest=tmp_path / "run_manifest.json", command="t"):
        rom._files.atomic_write_text(tmp_path / "a.json", "new", overwrite=True)
        rom._files.atomic_write_text(tmp_path / "b.json", "b")
        assert not (tmp_path / "b.json").exists()  # held until the run ends
    m = json.loads((tmp_path / "run_manifest.json").read_text())
    assert [(f["path"], f["bytes"], f["replaced_existing"]) for f in m["files"]] == [("a.json", 3, True),
                                                                                      ("b.json", 1, False)]


# -- 3. a failure keeps the result: tests/test_rom_io.py::test_cli_simulate_newton_failure_*


# -- 4. no tracebacks: OSError, KeyError, Ctrl-C; exit codes documented ---------------------------------------------------
def test_errors_are_one_line_with_the_documented_exit_codes(tmp_path, capsys, monkeypatch):
    rc = main(["simulate", "--model", str(tmp_path), "--inputs", "x.csv", "--out", str(tmp_path / "o.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and "is a directory" in err and "Traceback" not in err and err.count("\n") == 1
    import rom.cli.simulate as simulate

    for exc, code, text in ((PermissionError(13, "Permission denied", "m.json"), 2, "m.json: Permission denied"),
                            (KeyError("omega"), 2, "missing key 'omega'"), (OSError(28, "No space left", "o"), 1,
                                                                            "No space left"),
                            (KeyboardInterrupt(), 130, "interrupted"), (RuntimeError("boom"), 1, "--debug")):
        def boom(args, exc=exc):
            raise exc
        monkeypatch.setattr(simulate, "run", boom)
        assert main(["simulate", "--model", "m", "--inputs", "i", "--out", "o"]) == code
        err = capsys.readouterr().err
        assert text in err and "Traceback" not in err and err.count("\n") == 1, err
    assert main(["--debug", "simulate", "--model", "m", "--inputs", "i", "--out", "o"]) == 1
    assert "Traceback" in capsys.readouterr().err
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    assert "exit codes:" in text and all(f"  {c}" in text for c in ("0 ", "1 ", "2 ", "130"))


# -- 5. no half-written outputs: every output checked first, all written together or none --------------------------------
def test_drop_refuses_before_running_when_a_figure_exists(tmp_path, capsys):
    rom.save_model(tmp_path / "gear.json", rom.synthetic_gear_rom())
    out = tmp_path / "out"
    out.mkdir()
    (out / "drop_A_energy.png").write_text("mine")
    assert main(["drop", "--model", str(tmp_path / "gear.json"), "--case", "A", "--out", str(out)]) == 2
    assert sorted(os.listdir(out)) == ["drop_A_energy.png"] and "drop_A_energy.png exists" in capsys.readouterr().err


def test_a_write_failure_while_committing_leaves_no_output(tmp_path, monkeypatch):
    """Fault injection: the folder stops taking files after the first one (a full disk, lost permission)."""
    import rom._files as files
    from rom._files import OutputSet

    real = files.tempfile.mkstemp
    calls = []

    def failing(*a, **k):
        calls.append(1)
        if len(calls) > 1:
            raise PermissionError(13, "Permission denied", k.get("dir"))
        return real(*a, **k)

    monkeypatch.setattr(files.tempfile, "mkstemp", failing)
    with pytest.raises(PermissionError):
        with OutputSet([tmp_path / "o"], manifest=tmp_path / "o" / "run_manifest.json"):
            rom._files.atomic_write_text(tmp_path / "o" / "a.txt", "a")
            rom._files.atomic_write_text(tmp_path / "o" / "b.txt", "b")
    assert os.listdir(tmp_path / "o") == []
    calls.clear()
    monkeypatch.setattr(files.os, "replace", lambda *a: (_ for _ in ()).throw(OSError(5, "I/O error")))
    with pytest.raises(OSError):
        with OutputSet([tmp_path / "p"]):
            rom._files.atomic_write_text(tmp_path / "p" / "a.txt", "a")
    assert os.listdir(tmp_path / "p") == []


def test_sweep_interrupted_by_an_unwritable_folder_leaves_no_summary_or_figures(tmp_path, monkeypatch, capsys):
    """Fault injection mid-run: the second chunk cannot be written; the command fails, no partial outputs."""
    import rom.sweep._runner as runner

    real = runner._write_now
    calls = []

    def failing(path, data):
        calls.append(path)
        if "chunk_000001" in str(path):
            raise PermissionError(13, "Permission denied", str(path))
        return real(path, data)

    monkeypatch.setattr(runner, "_write_now", failing)
    out = tmp_path / "out"
    assert _sweep(tmp_path, SDOF, out) == 2
    assert "Permission denied" in capsys.readouterr().err
    assert sorted(os.listdir(out)) == ["chunks"]  # only the resume state
    monkeypatch.setattr(runner, "_write_now", real)
    assert _sweep(tmp_path, SDOF, out) == 0  # resumes from the chunk that was written
    assert json.loads((out / "summary.json").read_text())["chunks_resumed"] == 1


# -- 6. no exit 0 on failure ----------------------------------------------------------------------------------------------
def test_failures_exit_non_zero(tmp_path, capsys):
    every = dict(SDOF, distributions={"tire_damping": {"type": "uniform", "low": 6000, "high": 8000}})  # overdamped
    assert _sweep(tmp_path, every, tmp_path / "all") == 1
    s = json.loads((tmp_path / "all" / "summary.json").read_text())
    assert s["failed"] == s["cases"] == 40 and s["status"] != "ok"
    some = dict(SDOF, distributions={"tire_damping": {"type": "uniform", "low": 100, "high": 4000}})
    assert _sweep(tmp_path, some, tmp_path / "some") == 1
    share = json.loads((tmp_path / "some" / "summary.json").read_text())["failed_share"]
    assert 0 < share < 0.5
    assert _sweep(tmp_path, some, tmp_path / "some2", "--allow-failed", "0.5") == 0
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--only", "fundation"]) == 2
    assert not (tmp_path / "r").exists()
    rom.save_model(tmp_path / "m.json", sweep.default_free_model())
    (tmp_path / "rec.csv").write_text("t,y:wheel:z\n0,0\n0.001,0\n")
    assert main(["simulate", "--model", str(tmp_path / "m.json"), "--inputs", str(tmp_path / "rec.csv"),
                 "--out", str(tmp_path / "s.csv")]) == 2
    assert "no u:<dof> input column" in capsys.readouterr().err and not (tmp_path / "s.csv").exists()


# -- 7. no silent coercion; bounds checked before any case runs -----------------------------------------------------------
@pytest.mark.parametrize("change,match", [
    ({"n": 2.7}, "'n' must be an integer"),
    ({"n": True}, "'n' must be an integer"),
    ({"chunk_size": "10"}, "'chunk_size' must be an integer"),
    ({"distributions": {"height": {"type": "lognormal", "cv": -0.1}}}, "cv must be > 0"),
    ({"distributions": {"mass": {"type": "normal", "std": "5"}}}, "std must be a finite number"),
    ({"outputs": "peak_load_n"}, "'outputs' must be a non-empty list of strings"),
    ({"thresholds": {"peak_lod_n": 1.0}}, "thresholds"),
    ({"percentiles": [50, 150]}, r"percentiles\[1\]"),
    ({"confidence": 1.5}, "confidence"),
    ({"sensitivity": {"output": "nope"}}, "sensitivity.output"),
])
def test_bad_specs_are_refused_before_any_case_runs(tmp_path, capsys, change, match):
    out = tmp_path / "out"
    assert _sweep(tmp_path, dict(SDOF, **change), out) == 2
    err = capsys.readouterr().err
    assert "spec.json" in err
    import re

    assert re.search(match, err), err
    assert not (out / "chunks").exists()


def test_model_dofs_string_is_not_split_into_characters(tmp_path):
    d = rom.model_to_dict(rom.ModalROM([10.0], [0.01], [[1.0], [0.5]], ["a", "b"]))
    d["dofs"] = "ab"
    (tmp_path / "m.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match=r"m.json: 'dofs' must be a non-empty list of DOF-name strings"):
        rom.load_model(tmp_path / "m.json")


# -- 8. clear messages naming file, row/key and expected form -------------------------------------------------------------
def test_messages_name_file_row_and_expected_form(tmp_path, capsys):
    (tmp_path / "frf.npz").write_text("t,u:a\n0,1\n")
    with pytest.raises(ValueError, match="frf.npz: not an NPZ archive"):
        rom.load_frf_npz(tmp_path / "frf.npz")
    (tmp_path / "bom.csv").write_bytes("\ufefft,u:a\r\n0,1\r\n0.001,2\r\n".encode())
    assert list(rom.read_recording(tmp_path / "bom.csv").inputs) == ["a"]
    good = rom.model_to_dict(rom.ModalROM([10.0], [0.01], [[1.0], [0.5]], ["a", "b"]))
    for key, value, match in (("phi", [[1.0], [0.5, 2.0]], "m.json: 'phi' must be a rectangular"),
                              ("phi", [["x"], [0.5]], r"m.json: 'phi'\[0\]\[0\] must be a number"),
                              ("omega", [float("nan")], r"m.json: 'omega'\[0\] must be finite")):
        (tmp_path / "m.json").write_text(json.dumps(dict(good, **{key: value})))
        with pytest.raises(ValueError, match=match):
            rom.load_model(tmp_path / "m.json")
    (tmp_path / "short.csv").write_text("t,u:a\n0,1\n0.001\n")
    with pytest.raises(ValueError, match="short.csv: line 3 has 1 values but the header has 2 columns"):
        rom.read_recording(tmp_path / "short.csv")
    free = {"scenario": "free", "n": 4, "chunk_size": 4, "options": {"dt": 1e-3, "duration": 0.006},
            "distributions": {"amplitude": {"type": "normal", "cv": 0.1}}}
    assert _sweep(tmp_path, free, tmp_path / "free") == 0  # no model: the stand-in, no KeyError
    assert "stand-in" in json.loads((tmp_path / "free" / "summary.json").read_text())["inputs"]
    assert main(["sweep", "--help"]) == 0
    text = capsys.readouterr().out
    assert "SPEC format" in text and '"distributions"' in text and "lognormal" in text


# -- 9. time columns as data-acquisition systems export them --------------------------------------------------------------
def test_time_printed_to_9_digits_is_accepted_and_regularised(tmp_path):
    t = np.arange(30001) / 300.0  # 100 s at 300 Hz: printed steps differ in the 4th digit
    (tmp_path / "daq.csv").write_text("t,u:a\n" + "".join(f"{x:.9g},1\n" for x in t))
    with pytest.warns(UserWarning, match="uniform within its printed precision.*regularised"):
        rec = rom.read_recording(tmp_path / "daq.csv")
    assert rec.dt == pytest.approx(1 / 300, rel=1e-12) and np.max(np.abs(rec.t - t)) < 1e-10


@pytest.mark.parametrize("edit,match", [
    (lambda t: np.delete(t, 50), "line 52 .* a gap"),
    (lambda t: np.insert(t, 30, t[29]), "line 32 .* repeats the previous time"),
    (lambda t: t + np.where(np.arange(t.size) == 40, 1e-4, 0.0), "line 42 .* jitter beyond the printed precision"),
])
def test_gaps_repeats_and_jitter_are_refused_with_the_first_offending_line(tmp_path, edit, match):
    t = edit(np.arange(100) / 300.0)
    (tmp_path / "r.csv").write_text("t,u:a\n" + "".join(f"{x:.9g},1\n" for x in t))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=match):
            rom.read_recording(tmp_path / "r.csv")


def test_a_stage_run_in_the_second_process_gives_what_it_gives_in_one(tmp_path, monkeypatch):
    """reproduce runs its independent stages (SIDE_STAGES) in a second process beside the others; the
    merged run must equal a serial one: the same summary numbers, files and report sections, in order."""
    from rom.cli import reproduce

    monkeypatch.setattr(reproduce, "SIDE_STAGES", ("foundation",))
    runs = {}
    for how in ("side", "serial"):
        out = tmp_path / how
        argv = ["reproduce", "--quick", "--only", "foundation", "uncertainty", "--out", str(out)]
        assert main(argv + (["--serial"] if how == "serial" else [])) == 0
        summary = json.loads((out / "summary.json").read_text())
        files = sorted(e["path"] for e in json.loads((out / "run_manifest.json").read_text())["files"])
        sections = [ln for ln in (out / "report.md").read_text().splitlines() if ln.startswith("## ")]
        runs[how] = summary, files, sections
    (side, side_files, side_sections), (serial, serial_files, serial_sections) = runs["side"], runs["serial"]
    assert side["stages"]["foundation"]["process"] == "side" and "process" not in serial["stages"]["foundation"]
    assert side["foundation"] == serial["foundation"] and side["foundation"]
    assert side_files == serial_files and side_sections == serial_sections and len(side_sections) >= 2
    assert [k for k in side if k != "total_seconds"] == [k for k in serial if k != "total_seconds"]
