"""drive0708 CSV and RTKLIB .pos parsers: real files, consistent records, bad rows counted."""

from __future__ import annotations

import math

import pytest

from drivers.records import GpsFix, ImuSample, TruthState
from replay.importers import drive_csv, rtklib_pos
from tests.support.shared import drive0708

HEADER = ",".join(drive_csv.IMU_COLUMNS)


def test_imu_rows_parse_and_duplicates_skipped() -> None:
    lines = [
        HEADER,
        "2374,243261.8540,1.0,0.0,9.8,0.1,0.2,0.3,261906",
        "2374,243261.8640,1.0,0.0,9.8,0.1,0.2,0.3,261916",  # repeated measurement
        "2374,243261.8740,1.1,0.0,9.8,0.1,0.2,0.3,261926",
        "2374,oops,1,2,3,4,5,6,7",
        "1,2,3",
    ]
    stats = drive_csv.ParseStats()
    out = list(drive_csv.parse_imu(lines, imu_time_offset_s=-0.065, stats=stats))
    assert len(out) == 2 and stats.duplicates == 1 and stats.bad == 2
    assert out[1].stamp.time_ns is not None and out[0].stamp.time_ns is not None
    assert out[1].stamp.time_ns - out[0].stamp.time_ns == 20_000_000
    plain = next(drive_csv.parse_imu(lines[:2]))
    assert plain.stamp.time_ns is not None and out[0].stamp.time_ns is not None
    assert plain.stamp.time_ns - out[0].stamp.time_ns == 65_000_000


def test_rows_not_later_than_the_last_kept_are_counted_and_skipped() -> None:
    """A repeated or backward time (a logger restart, a replayed buffer): skipped, so each
    stream stays in time order and no GNSS epoch is applied twice."""
    imu = [
        HEADER,
        "2374,243261.8540,1.0,0.0,9.8,0.1,0.2,0.3,261906",
        "2374,243261.8640,1.1,0.0,9.8,0.1,0.2,0.3,261916",
        "2374,243261.8640,1.2,0.0,9.8,0.1,0.2,0.3,261916",  # the same time again
        "2374,243261.8000,1.3,0.0,9.8,0.1,0.2,0.3,261850",  # back in time
        "2374,243261.8740,1.4,0.0,9.8,0.1,0.2,0.3,261926",
    ]
    stats = drive_csv.ParseStats()
    samples = list(drive_csv.parse_imu(imu, stats=stats))
    assert [s.accel_x for s in samples] == [1.0, 1.1, 1.4]
    assert stats.out_of_order == 2 and stats.bad == 0 and stats.records == 3
    row = "2374,{sow},40.1,-105.1,1600.0,1,20,0.01,0.01,0.02,1.0,2.0,0.0,0.05,0.05,0.05"
    gnss = [",".join(drive_csv.GNSS_COLUMNS), *(row.format(sow=s) for s in (10, 11, 11, 9, 12))]
    stats = drive_csv.ParseStats()
    epochs = list(drive_csv.parse_gnss(gnss, stats=stats))
    fixes = [r for r in epochs if isinstance(r, GpsFix)]
    truth = [r for r in epochs if isinstance(r, TruthState)]
    assert [f.gps_tow_s for f in fixes] == [10.0, 11.0, 12.0] and len(truth) == 3
    assert stats.out_of_order == 2
    pos = ["%  GPST  latitude(deg) longitude(deg)  height(m)  Q  ns  sdn(m)  sde(m)  sdu(m)"]
    pos += [
        f"2374 {s:.3f}  40.1 -105.1  1600.0  1  20  0.01  0.01  0.02" for s in (10, 11, 11, 9, 12)
    ]
    stats = drive_csv.ParseStats()
    fixes = [r for r in rtklib_pos.parse_pos(pos, stats=stats) if isinstance(r, GpsFix)]
    assert [f.gps_tow_s for f in fixes] == [10.0, 11.0, 12.0] and stats.out_of_order == 2


def test_mounting_rotation_turns_z_up_into_z_down() -> None:
    lines = [HEADER, "2374,243261.8540,0.5,0.25,9.8,0.0,0.0,0.3,0"]
    sample = next(drive_csv.parse_imu(lines, mounting_rpy_deg=(180.0, 0.0, 0.0)))
    assert sample.accel_z == pytest.approx(-9.8)
    assert sample.accel_y == pytest.approx(-0.25)
    assert sample.gyro_z == pytest.approx(-0.3)


def test_real_drive_csv_and_pos_agree() -> None:
    folder = drive0708()
    with (folder / "imu.csv").open() as f:
        imu = list(drive_csv.parse_imu(f))
    assert len(imu) > 28_000 and all(isinstance(s, ImuSample) for s in imu)
    with (folder / "gnss_rtk.csv").open() as f:
        csv_records = list(drive_csv.parse_gnss(f))
    with (folder / "raw" / "gnss_1934_sf.pos").open() as f:
        pos_stats = drive_csv.ParseStats()
        pos_records = list(rtklib_pos.parse_pos(f, stats=pos_stats))
    assert pos_stats.bad == 0
    csv_fixes = [r for r in csv_records if isinstance(r, GpsFix)]
    pos_fixes = [r for r in pos_records if isinstance(r, GpsFix)]
    assert len(csv_fixes) == len(pos_fixes) == 1200
    assert sum(isinstance(r, TruthState) for r in pos_records) == 1200
    for a, b in zip(csv_fixes[::97], pos_fixes[::97], strict=True):
        assert a.time_utc_ns == b.time_utc_ns
        assert a.lat_rad is not None and b.lat_rad is not None
        assert abs(a.lat_rad - b.lat_rad) * 6.4e6 < 0.02
        assert a.vel_d is not None and b.vel_d is not None
        assert a.vel_d == pytest.approx(b.vel_d, abs=1e-3)  # NEU in .pos turned into NED
    assert imu[0].stamp.time_ns is not None
    assert 0 < (imu[0].stamp.time_ns - csv_fixes[0].stamp.arrival_ns) / 1e9 < 5
    assert math.isfinite(csv_fixes[500].speed_mps or math.nan)


def test_gnss_rows_quality_filter_and_bad_rows() -> None:
    header = ",".join(drive_csv.GNSS_COLUMNS)
    row = "2374,{sow},40.1,-105.1,1600.0,{q},20,0.01,0.01,0.02,1.0,2.0,0.0,0.05,0.05,0.05"
    lines = [
        header,
        *(row.format(sow=243261 + i, q=q) for i, q in enumerate((1, 2, 5, 0))),
        row.format(sow=243265, q=1).replace("40.1", "nan"),
    ]
    stats = drive_csv.ParseStats()
    fixes = [r for r in drive_csv.parse_gnss(lines, stats=stats) if isinstance(r, GpsFix)]
    assert len(fixes) == 3 and stats.bad == 1  # Q 0 (no solution) left out, nan refused
    assert "non-finite" in stats.errors[0]
    fixed = [r for r in drive_csv.parse_gnss(lines, max_quality=1) if isinstance(r, GpsFix)]
    assert len(fixed) == 1
    # truth only from RTK fixed and float epochs: a single-point fix (Q 5) is input only
    epochs = list(drive_csv.parse_gnss(lines))
    assert [type(r).__name__ for r in epochs] == ["GpsFix", "TruthState"] * 2 + ["GpsFix"]
    loose = list(drive_csv.parse_gnss(lines, truth_max_quality=5))
    assert sum(isinstance(r, TruthState) for r in loose) == 3
    pos = ["%  GPST  latitude(deg) longitude(deg)  height(m)  Q  ns  sdn(m)  sde(m)  sdu(m)"]
    pos += [
        f"2374 {i}.000  40.1 -105.1  1600.0  {q}  20  0.01  0.01  0.02"
        for i, q in enumerate((1, 2, 5))
    ]
    kinds = [type(r).__name__ for r in rtklib_pos.parse_pos(pos)]
    assert kinds == ["GpsFix", "TruthState"] * 2 + ["GpsFix"]
