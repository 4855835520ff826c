"""Import: rows out of time order. A row whose time jumps ahead is skipped on its own (it
used to be kept and cost every row after it); a repeated time and a clock stepping back
are still skipped; a file that loses much of itself to this is warned about."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest

from drivers.records import GpsFix, ImuSample
from memsnav.cli import main
from recorder.reader import read_messages
from replay.importers import drive_csv, rtklib_pos
from replay.importers.drive_csv import LOOKAHEAD_ROWS, ParseStats
from tests.support.shared import drive0708

IMU_HEADER = ",".join(drive_csv.IMU_COLUMNS)
GNSS_HEADER = ",".join(drive_csv.GNSS_COLUMNS)
SOW0 = 243261.854


def imu_line(i: int, *, sow: float | None = None, week: int = 2374) -> str:
    """Row i of a 100 Hz log; the measurements differ on every row (no duplicates)."""
    sow = SOW0 + 0.01 * i if sow is None else sow
    return f"{week},{sow:.4f},{1.0 + 0.001 * i:.6f},0.0,9.8,0.1,0.2,0.3,{10 * i}"


def gnss_line(i: int, *, week: int = 2374) -> str:
    """Epoch i of a 4 Hz solution."""
    sow = 243258.5 + 0.25 * i
    return f"{week},{sow:.3f},40.1,-105.1,1600.0,1,20,0.01,0.01,0.02,1.0,2.0,0.0,0.05,0.05,0.05"


def _imu(lines: list[str]) -> tuple[list[int], ParseStats]:
    stats = ParseStats()
    samples = list(drive_csv.parse_imu([IMU_HEADER, *lines], stats=stats))
    return [s.timer_ticks for s in samples if s.timer_ticks is not None], stats


@pytest.mark.parametrize(
    "glitched",
    [[0], [20], list(range(20, 20 + LOOKAHEAD_ROWS // 2)), [48]],
    ids=["first row", "one row", "a run of rows", "next to last"],
)
def test_rows_that_jump_ahead_are_skipped_and_the_rest_kept(glitched: list[int]) -> None:
    lines = [imu_line(i) for i in range(50)]
    for i in glitched:
        lines[i] = imu_line(i, sow=SOW0 + 0.01 * i + 3600.0)  # an hour ahead
    ticks, stats = _imu(lines)
    assert ticks == [10 * i for i in range(50) if i not in glitched]
    assert stats.out_of_order == len(glitched) and stats.records == 50 - len(glitched)


def test_a_gnss_epoch_a_week_ahead_is_skipped_in_the_csv_and_the_pos_file() -> None:
    lines = [gnss_line(i, week=2375 if i == 7 else 2374) for i in range(20)]
    stats = ParseStats()
    fixes = list(drive_csv.parse_gnss([GNSS_HEADER, *lines], stats=stats))
    tows = [f.gps_tow_s for f in fixes if isinstance(f, GpsFix)]
    assert tows == [243258.5 + 0.25 * i for i in range(20) if i != 7]
    assert stats.out_of_order == 1
    pos = ["%  GPST  latitude(deg) longitude(deg)  height(m)  Q  ns  sdn(m)  sde(m)  sdu(m)"]
    pos += [
        f"{2375 if i == 7 else 2374} {243258.5 + 0.25 * i:.3f}  40.1 -105.1  1600.0  1  20"
        "  0.01  0.01  0.02"
        for i in range(20)
    ]
    stats = ParseStats()
    fixes = [r for r in rtklib_pos.parse_pos(pos, stats=stats) if isinstance(r, GpsFix)]
    assert len(fixes) == 19 and stats.out_of_order == 1
    assert all(f.gps_week == 2374 for f in fixes)


def test_repeats_and_a_replayed_buffer_are_still_skipped_then_a_glitch_too() -> None:
    """The rule the docs gave stays: a repeated time and rows stepping back (a buffer
    written again) are skipped and the rows before them kept; a later glitch row costs
    itself only."""
    order = [*range(60), 59, *range(30, 60), *range(60, 100)]  # 59 twice, 30..59 replayed
    lines = [imu_line(i) for i in order]
    lines = [line.replace(",9.8,", f",9.{k},") for k, line in enumerate(lines)]  # no dups
    lines[-20] = imu_line(80, sow=SOW0 + 0.8 + 3600.0)
    ticks, stats = _imu(lines)
    assert ticks == [10 * i for i in range(100) if i != 80]
    assert stats.out_of_order == 1 + 30 + 1


def test_a_clock_that_steps_back_for_good_is_warned_about(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """drive0708 whose IMU clock steps back an hour at row 3000 and stays there: the rows
    after the step are skipped (as the docs say), and the summary and stderr say that most
    of the file went."""
    data = drive0708()
    rows = (data / "imu.csv").read_text().splitlines()
    for k in range(3001, len(rows)):
        cells = rows[k].split(",")
        cells[1] = f"{float(cells[1]) - 3600.0:.4f}"
        rows[k] = ",".join(cells)
    imu = tmp_path / "imu.csv"
    imu.write_text("\n".join(rows) + "\n")
    args = ["--imu-csv", str(imu), "--gnss-csv", str(data / "gnss_rtk.csv")]
    assert main(["import", "--json", *args, "-o", str(tmp_path / "x.mcap")]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    skipped = summary["imu_out_of_order_skipped"]
    assert skipped > 0.8 * len(rows)
    assert summary["warnings"] == [
        f"IMU: {skipped} of {len(rows) - 1} rows skipped ({skipped / (len(rows) - 1):.0%}): "
        f"{skipped} out of time order, 0 that do not parse"
    ]
    assert f"memsnav import: warning: IMU: {skipped} of" in captured.err


def test_drive0708_with_one_row_an_hour_ahead_loses_that_row_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The reviewer's case on the whole drive: it kept 25 % of the IMU rows, exit 0."""
    data = drive0708()
    rows = (data / "imu.csv").read_text().splitlines()
    cells = rows[3000].split(",")
    cells[1] = f"{float(cells[1]) + 3600.0:.4f}"
    rows[3000] = ",".join(cells)
    imu = tmp_path / "imu.csv"
    imu.write_text("\n".join(rows) + "\n")
    out = tmp_path / "glitch.mcap"
    args = ["--imu-csv", str(imu), "--gnss-csv", str(data / "gnss_rtk.csv"), "-o", str(out)]
    assert main(["import", "--json", *args]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["imu_samples"] == 29_038 - 1  # drive0708 gives 29,038 samples
    assert summary["imu_out_of_order_skipped"] == 1 and summary["warnings"] == []
    assert summary["gps_fixes"] == 1186
    imu = [m.record for m in read_messages(out, ["/imu/imu"])]
    times = [r.stamp.time_ns for r in imu if isinstance(r, ImuSample) and r.stamp.time_ns]
    assert len(times) == summary["imu_samples"]
    assert all(b > a for a, b in itertools.pairwise(times))
    assert (times[-1] - times[0]) * 1e-9 < 310  # the 300 s drive, not an hour more
