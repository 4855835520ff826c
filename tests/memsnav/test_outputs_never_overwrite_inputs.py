"""A command told to write over its own input refuses, and the input stays whole."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from memsnav.cli import main
from recorder.mcapscan import McapScan
from tests.support.shared import drive0708


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("sim") / "drive.mcap"
    assert main(["simulate", "-o", str(path), "--duration", "20"]) == 0
    return path


def _messages(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in McapScan(f).messages())


@pytest.mark.parametrize(
    "command",
    [
        ["export", "{x}", "--format", "gpx", "-o", "{x}"],
        ["model", "{x}", "--quiet", "--sensor-model", "{x}"],
        ["replay", "{x}", "-o", "{x}"],
    ],
)
def test_a_recording_named_as_the_output_is_left_whole(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], command: list[str]
) -> None:
    # export replaced a recording by its GPX, model by a sensor-model file (exit 0)
    mine = tmp_path / "mine.mcap"
    shutil.copy(recording, mine)
    before = mine.read_bytes()
    assert main([part.replace("{x}", str(mine)) for part in command]) in (1, 2)
    assert "is an input" in capsys.readouterr().err
    assert mine.read_bytes() == before and _messages(mine) > 1000


def test_an_import_named_over_its_imu_file_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    imu = tmp_path / "imu.csv"
    imu.write_text((drive0708() / "imu.csv").read_text()[:20_000])
    before = imu.read_bytes()
    gnss = drive0708() / "gnss_rtk.csv"
    args = ["import", "--imu-csv", str(imu), "--gnss-csv", str(gnss), "-o", str(imu)]
    assert main(args) == 2
    assert "is an input" in capsys.readouterr().err
    assert imu.read_bytes() == before


def test_an_export_into_a_missing_directory_is_one_line(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["export", str(recording), "-o", str(tmp_path / "no" / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("memsnav export: ") and len(err.splitlines()) == 1
