"""CLI front ends of the flight and gust studies: clear errors on bad input (no simulation needed)."""

import rom
from rom.cli import main


def test_flight_cli_rejects_a_wing_without_load_dofs(tmp_path, capsys):
    bad = rom.ModalROM([188.0], [0.02], [[1.0]], ("tip:z",))
    path = tmp_path / "bad.json"
    rom.save_model(path, bad)
    assert main(["flight", "--out", str(tmp_path / "o"), "--model", str(path)]) == 2
    assert "area1:z" in capsys.readouterr().err


def test_gust_cli_rejects_bad_lengths_and_speeds(tmp_path, capsys):
    assert main(["gust", "--out", str(tmp_path), "--lengths", "5", "50"]) == 2
    assert "9..107" in capsys.readouterr().err
    assert main(["gust", "--out", str(tmp_path), "--speeds", "-80"]) == 2
    assert "positive" in capsys.readouterr().err


def test_flight_cli_never_overwrites(tmp_path, capsys):
    (tmp_path / "flight_summary.json").write_text("{}")
    assert main(["flight", "--out", str(tmp_path)]) == 2
    assert "exists" in capsys.readouterr().err
