"""CSV and MCAP loading: time columns, rates, units, gaps."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from calibration import inputs
from calibration.prepare import ModelInputError
from drivers.records import ImuSample, ImuVariant, Stamp, TimeQuality
from recorder.writer import write_file


def _write(path: Path, header: str, rows: np.ndarray) -> Path:
    np.savetxt(path, rows, delimiter=",", header=header, comments="", fmt="%.12g")
    return path


def test_time_column_in_nanoseconds_gives_the_rate(tmp_path: Path) -> None:
    t_ns = 1_700_000_000_000_000_000 + np.arange(1000) * 10_000_000  # 100 Hz
    path = tmp_path / "a.csv"
    path.write_text("time_ns,gyro_z\n" + "".join(f"{t},{0.001 * i}\n" for i, t in enumerate(t_ns)))
    (s,) = inputs.load(path)
    assert s.name == "gyro_z"
    assert s.unit == "rad/s"
    assert s.rate_hz == pytest.approx(100.0)
    assert s.time_s is not None and s.time_s[-1] == pytest.approx(9.99)


def test_named_time_column_gaps_and_rate_disagreement(tmp_path: Path) -> None:
    t = np.arange(2000) / 20.0
    t[1000:] += 5.0  # a 5 s gap
    path = _write(tmp_path / "b.csv", "sow,acc_x_mps2", np.column_stack([t, np.zeros_like(t)]))
    (s,) = inputs.load(path, time_column="sow")
    assert s.rate_hz == pytest.approx(20.0)
    assert s.unit == "m/s^2"
    assert any("1 gaps" in w for w in s.warnings)
    (s,) = inputs.load(path, rate_hz=50.0, time_column="sow")
    assert s.rate_hz == 50.0
    assert any("disagrees" in w for w in s.warnings)
    with pytest.raises(ModelInputError, match="no time column 'clock'"):
        inputs.load(path, time_column="clock")


def test_units_convert_to_si(tmp_path: Path) -> None:
    path = _write(tmp_path / "c.csv", "gyro_z,accel_z", np.array([[1.0, -1.0], [2.0, -1.0]]))
    by_deg = {s.name: s for s in inputs.load(path, ["gyro_z"], 20.0, "deg/s")}
    assert by_deg["gyro_z"].values[1] == pytest.approx(math.radians(2.0))
    by_g = {s.name: s for s in inputs.load(path, ["accel_z"], 20.0, "g")}
    assert by_g["accel_z"].values[0] == pytest.approx(-9.80665)
    with pytest.raises(ModelInputError, match="not one of"):
        inputs.load(path, None, 20.0, "furlong/fortnight")


def test_time_must_increase(tmp_path: Path) -> None:
    path = _write(tmp_path / "d.csv", "time,x", np.array([[0.0, 1], [0.1, 2], [0.1, 3], [0.3, 4]]))
    with pytest.raises(ModelInputError, match="do not increase"):
        inputs.load(path)


def test_missing_file_and_unit_on_mcap(tmp_path: Path) -> None:
    with pytest.raises(ModelInputError, match="no such file"):
        inputs.load(tmp_path / "none.csv")
    (tmp_path / "x.mcap").write_bytes(b"")
    with pytest.raises(ModelInputError, match="SI units already"):
        inputs.load(tmp_path / "x.mcap", unit="deg/s")


def test_mcap_samples_before_the_time_lock_are_left_out(tmp_path: Path) -> None:
    """A daemon recording's times jump back when PPS locks; model only the locked part."""
    t0 = 1_800_000_000 * 10**9
    step = 50_000_000
    early = [  # NMEA-only times, 200 ms ahead of the truth
        ImuSample(
            Stamp(i * step, t0 + i * step + 200_000_000, TimeQuality.NMEA_ONLY),
            ImuVariant.SIMULATED,
            gyro_z=0.001 * (i % 7),
        )
        for i in range(40)
    ]
    locked = [
        ImuSample(
            Stamp(i * step, t0 + i * step, TimeQuality.PPS_LOCKED),
            ImuVariant.SIMULATED,
            gyro_z=0.001 * (i % 5),
        )
        for i in range(40, 400)
    ]
    path = tmp_path / "daemon.mcap"
    write_file(path, [("imu", s) for s in early + locked])
    (series,) = inputs.load(path)
    assert series.name == "gyro_z"
    assert series.values.size == len(locked)
    assert series.rate_hz == pytest.approx(20.0)
    assert any("before the time lock" in w for w in series.warnings)


def test_csv_with_a_byte_order_mark(tmp_path: Path) -> None:
    """Excel's "CSV UTF-8" starts with U+FEFF: the time column was not found."""
    path = _write(
        tmp_path / "bom.csv", "time,accel_x", np.column_stack([np.arange(300) / 20.0] * 2)
    )
    path.write_text("\ufeff" + path.read_text(), encoding="utf-8")
    (s,) = inputs.load(path)
    assert s.name == "accel_x"
    assert s.rate_hz == pytest.approx(20.0)


def test_static_csv_may_ignore_its_time_column(tmp_path: Path) -> None:
    rows = np.column_stack([np.tile(np.arange(3) / 20.0, 2), np.arange(6.0)])
    path = _write(tmp_path / "pos.csv", "time,accel_x", rows)
    with pytest.raises(ModelInputError, match="do not increase"):
        inputs.load_csv(path, ["accel_x"], 1.0)
    (s,) = inputs.load_csv(path, ["accel_x"], 1.0, timed=False)
    assert s.values.tolist() == list(range(6)) and s.time_s is None
