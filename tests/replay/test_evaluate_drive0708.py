"""Import the real drive0708-part1 and evaluate it: the Table 4 layout for a real drive."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from memsnav.cli import main
from tests.replay.test_import_drive0708 import import_drive0708

PNG = b"\x89PNG\r\n\x1a\n"


def test_import_then_evaluate_gives_the_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    drive = tmp_path / "drive0708.mcap"
    assert import_drive0708(drive) == 0
    capsys.readouterr()
    report = tmp_path / "report"
    rc = main(
        [
            "evaluate",
            str(drive),
            "--intervals",
            "1,60",
            "--models",
            "paper-ar,full",
            "--report",
            str(report),
            "--json",
            "--workers",
            "2",
        ]
    )
    assert rc == 0
    captured = capsys.readouterr()
    results = json.loads(captured.out)["results"]
    assert "[evaluate]" in captured.err  # progress on stderr
    rows = {(r["model"], r["interval_s"]): r for r in results}
    assert set(rows) == {("paper-ar", 1), ("paper-ar", 60), ("full", 1), ("full", 60)}
    for row in results:
        spelled = {"model", "interval_s", "rms_north_m", "rms_east_m", "rms_h_m", "runs"}
        assert set(row) == spelled | {"coverage"}
        assert row["runs"] == 1
        assert row["rms_h_m"] == pytest.approx(
            (row["rms_north_m"] ** 2 + row["rms_east_m"] ** 2) ** 0.5
        )
    # RTK is the GPS input and the truth: with updates every second both stay close;
    # coasting for 60 s the paper's model drifts far, the full model much less
    assert rows[("paper-ar", 1)]["rms_h_m"] < 5.0
    assert rows[("paper-ar", 60)]["rms_h_m"] > 5 * rows[("paper-ar", 1)]["rms_h_m"]
    assert rows[("full", 60)]["rms_h_m"] < rows[("paper-ar", 60)]["rms_h_m"]
    # the report folder: tables, JSON, and the figures as PNG
    assert json.loads((report / "results.json").read_text())["results"] == results
    assert "paper-ar" in (report / "table4.md").read_text()
    for name in (
        "fig14_trajectory_1s.png",
        "fig16_errors_1s.png",
        "fig_errors_60s.png",
        "rms_vs_interval.png",
    ):
        assert (report / name).read_bytes().startswith(PNG), name
