"""``memsnav evaluate``: bad input is an error message and exit code 2, not a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from drivers.records import ImuSample, ImuVariant, Stamp, TimeQuality
from memsnav.cli import main
from recorder.writer import write_file


def _no_truth(path: Path) -> Path:
    stamp = Stamp(arrival_ns=1, time_ns=1_700_000_000_000_000_000, quality=TimeQuality.PPS_LOCKED)
    write_file(path, [("imu", ImuSample(stamp=stamp, variant=ImuVariant.SIMULATED, gyro_z=0.0))])
    return path


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--models", "paper-xx"], "models ['paper-xx']"),
        (["--intervals", "0,5"], "intervals"),
        (["--sensor-model", "no-such-model"], "no shipped sensor model"),
        ([], "no truth channel"),
    ],
)
def test_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    drive = _no_truth(tmp_path / "x.mcap")
    assert main(["evaluate", str(drive), "--workers", "1", "--quiet", *extra]) == 2
    assert message in capsys.readouterr().err


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", str(tmp_path / "none.mcap")]) == 2
    assert "no such file" in capsys.readouterr().err
