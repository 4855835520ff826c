"""Import: what the cells of a row may hold. A NaN or empty velocity or sigma is unknown
(left out of the fix), not poison for the filter; the header names the columns, in any
order; an infinite counter and a UTF-8 BOM are handled."""

from __future__ import annotations

import datetime as dt
import json
import math
from pathlib import Path

import pytest

from drivers.gpstime import utc_datetime_to_ns
from drivers.records import GpsFix, TruthState
from memsnav.cli import main
from replay.importers import drive_csv, rtklib_pos
from replay.importers.drive_csv import ParseStats
from tests.support.shared import drive0708

IMU_HEADER = ",".join(drive_csv.IMU_COLUMNS)
GNSS_HEADER = ",".join(drive_csv.GNSS_COLUMNS)
POS_HEADER = (
    "%  GPST  latitude(deg) longitude(deg)  height(m)  Q  ns  sdn(m)  sde(m)  sdu(m)"
    "  sdne(m)  sdeu(m)  sdun(m)  age(s)  ratio  vn(m/s)  ve(m/s)  vu(m/s)  sdvn  sdve  sdvu"
)


def gnss_line(i: int, sd: str = "0.01,0.02,0.03", vel: str = "1.0,2.0,0.5,0.05,0.06,0.07") -> str:
    return f"2374,{243258.5 + 0.25 * i:.3f},40.1,-105.1,1600.0,1,20,{sd},{vel}"


def pos_line(i: int, sd: str = "0.01 0.02 0.03", vel: str = "1.0 2.0 -0.5 0.05 0.06 0.07") -> str:
    return f"2374 {243258.5 + 0.25 * i:.3f} 40.1 -105.1 1600.0 1 20 {sd} 0 0 0 0.0 0.0 {vel}"


def _fixes(records: list[GpsFix | TruthState]) -> list[GpsFix]:
    return [r for r in records if isinstance(r, GpsFix)]


def _velocity(fix: GpsFix) -> tuple[float | None, ...]:
    return (fix.vel_n, fix.vel_e, fix.vel_d, fix.speed_mps, fix.track_rad, fix.sigma_vel_mps)


def test_a_non_finite_velocity_or_sigma_is_left_out_of_the_fix() -> None:
    """In the CSV and in the .pos file alike: a velocity with a NaN or inf component goes
    with its sigma, a NaN sigma is None (the filter's default), the epoch is kept."""
    csv = [
        GNSS_HEADER,
        gnss_line(0),
        gnss_line(1, vel="nan,nan,nan,nan,nan,nan"),  # what pandas writes for unknown
        gnss_line(2, sd="nan,0.02,0.03", vel="1.0,inf,0.5,0.05,0.06,0.07"),
        gnss_line(3, vel="1.0,2.0,0.5,0.05,nan,0.07"),
    ]
    pos = [
        POS_HEADER,
        pos_line(0),
        pos_line(1, vel="nan nan nan 0.05 0.06 0.07"),
        pos_line(2, sd="nan 0.02 0.03", vel="1.0 inf -0.5 0.05 0.06 0.07"),
        pos_line(3, vel="1.0 2.0 -0.5 0.05 nan 0.07"),
    ]
    csv_stats, pos_stats = ParseStats(), ParseStats()
    from_csv = list(drive_csv.parse_gnss(csv, stats=csv_stats))
    from_pos = list(rtklib_pos.parse_pos(pos, stats=pos_stats))
    for records, stats in ((from_csv, csv_stats), (from_pos, pos_stats)):
        fixes = _fixes(records)
        assert len(fixes) == 4 and stats.bad == 0
        assert fixes[0].vel_d == 0.5 and fixes[0].sigma_vel_mps == 0.06
        assert fixes[0].speed_mps == pytest.approx(math.hypot(1.0, 2.0))
        assert _velocity(fixes[1]) == (None,) * 6 and fixes[1].sigma_n_m == 0.01
        assert _velocity(fixes[2]) == (None,) * 6
        assert fixes[2].sigma_n_m is None and fixes[2].sigma_e_m == 0.02
        assert fixes[3].vel_n == 1.0 and fixes[3].sigma_vel_mps is None
        truth = [r for r in records if isinstance(r, TruthState)]
        assert [t.vel_n for t in truth] == [1.0, None, None, 1.0]


def test_a_gnss_csv_with_empty_velocity_cells_gives_positions() -> None:
    lines = [
        GNSS_HEADER,
        gnss_line(0, vel=",,,,,"),
        gnss_line(1, sd=",,", vel=",,,0.05,0.06,0.07"),  # no sigmas either
    ]
    stats = ParseStats()
    fixes = _fixes(list(drive_csv.parse_gnss(lines, stats=stats)))
    assert stats.bad == 0 and len(fixes) == 2
    assert [_velocity(f) for f in fixes] == [(None,) * 6] * 2
    assert fixes[0].lat_rad == pytest.approx(math.radians(40.1)) and fixes[0].sigma_n_m == 0.01
    assert fixes[1].sigma_n_m is None and fixes[1].sigma_e_m is None
    bad = [GNSS_HEADER, gnss_line(0).replace(",1600.0,", ",,")]  # a position is required
    stats = ParseStats()
    assert list(drive_csv.parse_gnss(bad, stats=stats)) == [] and stats.bad == 1


def test_drive0708_with_nan_velocities_is_still_evaluated(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The reviewer's case: NaN velocities and sigmas in every other GNSS row gave null RMS
    with coverage 1.0 for every model; the fixes without velocity still aid the filter."""
    data = drive0708()
    rows = (data / "gnss_rtk.csv").read_text().splitlines()
    for k in range(1, len(rows), 2):
        rows[k] = ",".join(rows[k].split(",")[:10] + ["nan"] * 6)
    gnss = tmp_path / "gnss.csv"
    gnss.write_text("\n".join(rows) + "\n")
    out = tmp_path / "nan.mcap"
    args = ["--imu-csv", str(data / "imu.csv"), "--gnss-csv", str(gnss), "-o", str(out)]
    assert main(["import", "--json", *args]) == 0
    assert json.loads(capsys.readouterr().out)["gps_fixes"] == 1186
    assert main(["evaluate", str(out), "--models", "full", "--intervals", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)["results"][0]
    assert result["rms_h_m"] is not None and result["rms_h_m"] < 0.5
    assert result["coverage"] > 0.9


def test_a_header_in_another_order_is_read_by_its_names() -> None:
    imu = [IMU_HEADER, "2374,243261.8540,1.1,1.2,9.8,0.01,0.02,0.03,261906"]
    gyro_first = [0, 1, 5, 6, 7, 2, 3, 4, 8]
    shuffled = [[line.split(",")[i] for i in gyro_first] for line in imu]
    expected = list(drive_csv.parse_imu(imu))
    stats = ParseStats()
    got = list(drive_csv.parse_imu([",".join(c) for c in shuffled], stats=stats))
    assert got == expected and stats.bad == 0
    assert got[0].accel_x == 1.1 and got[0].gyro_z == 0.03
    gnss = [GNSS_HEADER, gnss_line(0)]
    backwards = [",".join(reversed(line.split(","))) for line in gnss]
    assert list(drive_csv.parse_gnss(backwards)) == list(drive_csv.parse_gnss(gnss))


def test_a_header_with_missing_or_unknown_names_refuses_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = [IMU_HEADER.replace("acc_x_mps2", "ax"), "2374,243261.854,1.1,1.2,9.8,0.0,0.0,0.0,1"]
    stats = ParseStats()
    assert list(drive_csv.parse_imu(lines, stats=stats)) == []
    assert stats.bad == 1 and stats.rows == 0
    assert "missing ['acc_x_mps2'], unknown ['ax']" in stats.errors[0]
    assert stats.errors[0].startswith("line 1: unexpected header")
    imu = tmp_path / "imu.csv"
    imu.write_text("\n".join(lines) + "\n")
    out = tmp_path / "x.mcap"
    args = ["--imu-csv", str(imu), "--gnss-csv", str(drive0708() / "gnss_rtk.csv")]
    assert main(["import", "--json", *args, "-o", str(out)]) == 2
    summary = json.loads(capsys.readouterr().out)
    assert summary["written"] is False and summary["imu_bad_rows"] == 1
    assert not out.exists()


def test_an_infinite_counter_is_a_bad_row() -> None:
    lines = [
        IMU_HEADER,
        "2374,243261.854,1.1,1.2,9.8,0.0,0.0,0.0,261906",
        "2374,243261.864,1.2,1.2,9.8,0.0,0.0,0.0,inf",
        "2374,243261.874,1.3,1.2,9.8,0.0,0.0,0.0,1e400",
        "2374,1e300,1.4,1.2,9.8,0.0,0.0,0.0,261936",  # a time out of any range
        "2374,243261.894,1.5,1.2,9.8,0.0,0.0,0.0,261946",
    ]
    stats = ParseStats()
    samples = list(drive_csv.parse_imu(lines, stats=stats))
    assert [s.accel_x for s in samples] == [1.1, 1.5]
    assert stats.bad == 3 and [e.split(":")[0] for e in stats.errors] == [
        "line 3",
        "line 4",
        "line 5",
    ]


def test_a_utf8_bom_before_the_header_is_not_a_row() -> None:
    lines = ["\ufeff" + IMU_HEADER, "2374,243261.854,1.1,1.2,9.8,0.0,0.0,0.0,261906"]
    stats = ParseStats()
    assert len(list(drive_csv.parse_imu(lines, stats=stats))) == 1
    assert stats.bad == 0 and stats.rows == 1
    # a .pos file: the header names the time system, so it must not be lost to the BOM
    pos = ["\ufeff%  UTC  latitude(deg) longitude(deg)  height(m)  Q  ns  sdn(m)  sde(m)  sdu(m)"]
    pos.append("2025/07/08 19:34:00.000 40.1 -105.1 1600.0 1 20 0.01 0.01 0.02")
    stats = ParseStats()
    fixes = _fixes(list(rtklib_pos.parse_pos(pos, stats=stats)))
    assert stats.bad == 0 and len(fixes) == 1
    # 19:34:00 UTC as written, not read as GPST (18 s off)
    assert fixes[0].time_utc_ns == utc_datetime_to_ns(dt.datetime(2025, 7, 8, 19, 34))
