"""``python -m rom static`` end to end on Table 2 with the one-mode stand-in."""


import identification
import rom
from rom.cli import main


def test_cli_static(tmp_path, capsys):
    lin = tmp_path / "linear.json"
    rom.save_model(lin, rom.landing_gear_stand_in(1))
    csv = identification.write_static_test(tmp_path / "table2.csv", identification.landing_gear_table_test())
    out = tmp_path / "nonlinear.json"
    argv = ["static", "--model", str(lin), "--static", str(csv), "--out", str(out), "--method", "output-error"]
    assert main(argv) == 0
    assert (tmp_path / "nonlinear.png").stat().st_size > 1000
    model = rom.load_model(out)
    assert model.cubic is not None and model.quadratic is not None
    rec = model.meta["identification"]["static"]
    assert rec["rms_m"] <= 0.335e-3 and "Table 2" in rec["source"]
    assert "validity" in model.meta
    text = capsys.readouterr().out
    assert "RMS displacement error" in text
    # never overwrite without being told
    assert main(argv) == 2
    assert main(argv + ["--overwrite", "--method", "direct", "--terms", "cubic"]) == 0
    assert rom.load_model(out).quadratic is None
    # a DOF the model does not have is a clear error, not a crash
    bad = tmp_path / "bad.csv"
    bad.write_text("load:nose:z,y:nose:z\n100,0.001\n200,0.002\n300,0.003\n")
    assert main(["static", "--model", str(lin), "--static", str(bad), "--out", str(tmp_path / "x.json")]) == 2
    assert "nose:z" in capsys.readouterr().err
