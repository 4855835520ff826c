"""``memsnav calibrate`` and ``memsnav model`` refusing bad input with one line, and
writing strict JSON (found in a review from a new user's seat)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from calibration import jsonout
from calibration.accel import PAPER_GRAVITY
from calibration.gyro import paper_schedule_deg_s
from drivers.records import ImuSample, ImuVariant, Stamp, TimeQuality
from fusion.sensor_model import load
from memsnav.cli import main
from recorder.writer import write_file
from tests.calibration.synth import white

RATE = 20.0
FACES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])


def test_json_output_replaces_non_finite_numbers() -> None:
    value = {"a": [1.0, math.nan, {"b": math.inf}], "c": (-math.inf, 2), "d": "nan"}
    assert (
        jsonout.dumps(value, indent=None)
        == '{"a": [1.0, null, {"b": null}], "c": [null, 2], "d": "nan"}'
    )


def _strict_json(text: str) -> Any:
    """json.loads accepts NaN and Infinity; a JSON parser (JavaScript's, jq) does not."""

    def refuse(name: str) -> None:
        raise AssertionError(f"{name} in the JSON output")

    return json.loads(text, parse_constant=refuse)


def _error_line(err: str, command: str) -> str:
    """The command's one-line error: no traceback, no numpy warning before it."""
    assert err.startswith(f"memsnav {command}: error: "), err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    return err


def _gyro_table(path: Path, scale: float = 1.0, seed: int = 0) -> Path:
    """One run of the paper's schedule, ``scale`` = the unit factor (57.3 for deg/s)."""
    rates = np.radians(paper_schedule_deg_s())
    t = np.arange(0, 33 * 20.0, 1 / RATE)
    rng = np.random.default_rng(seed)
    x = (1 - 0.004) * rates[(t // 20.0).astype(int)] + math.radians(0.28)
    x = (x + rng.normal(0, 1e-3, t.size)) * scale
    np.savetxt(path, np.column_stack([t, x]), delimiter=",", header="time,gyro_z", comments="")
    return path


def _static_positions(path: Path, scale: float = 1.0, time: bool = False) -> Path:
    """Six faces, 50 rows each; ``time``: a time column restarting at every position."""
    refs = np.repeat(FACES, 50, axis=0)
    rng = np.random.default_rng(1)
    meas = (1 - 0.001) * refs * PAPER_GRAVITY + 0.02 + rng.normal(0, 1e-3, refs.shape)
    cols = [meas * scale, refs]
    header = "accel_x,accel_y,accel_z,ref_x,ref_y,ref_z"
    if time:
        cols.insert(0, np.tile(np.arange(50) / RATE, 6)[:, None])
        header = "time," + header
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=header, comments="")
    return path


def _rotating(path: Path, rate_deg_s: float = 15.0) -> Path:
    t = np.arange(0, 90, 1 / RATE)
    w = math.radians(rate_deg_s)
    noise = np.random.default_rng(0).normal(0, 1e-3, (t.size, 3))
    data = np.column_stack(
        [
            PAPER_GRAVITY * np.cos(w * t) + 0.02,
            PAPER_GRAVITY * np.sin(w * t) - 0.01,
            np.full_like(t, 0.03) - (PAPER_GRAVITY if rate_deg_s == 0 else 0.0),
        ]
    )
    if rate_deg_s == 0:  # a table that stood still, level: gravity on accel_z only
        data[:, :2] = [0.02, -0.01]
    data = data + noise
    header = "time,accel_x,accel_y,accel_z"
    np.savetxt(path, np.column_stack([t, data]), delimiter=",", header=header, comments="")
    return path


def _imu_mcap(path: Path, n: int, early: int = 0) -> Path:
    """A static gyro_z recording at 20 Hz; the first ``early`` samples stamped from NMEA."""
    gz = white(3e-4, RATE, n, seed=7)
    t0 = 1_800_000_000 * 10**9
    samples = []
    for i in range(n):
        quality = TimeQuality.NMEA_ONLY if i < early else TimeQuality.PPS_LOCKED
        stamp = Stamp(arrival_ns=i * 50_000_000, time_ns=t0 + i * 50_000_000, quality=quality)
        samples.append(("imu", ImuSample(stamp, ImuVariant.SIMULATED, gyro_z=float(gz[i]))))
    write_file(path, samples)
    return path


# --- 2: strict JSON -----------------------------------------------------------------------


def test_calibrate_json_of_one_run_has_null_not_nan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """One run has no run-to-run std: it was printed as NaN, which is not JSON."""
    assert main(["calibrate", "gyro", str(_gyro_table(tmp_path / "g.csv")), "--json"]) == 0
    out = _strict_json(capsys.readouterr().out)
    assert out["summary"]["gyro_z"]["bias_std"] is None
    assert out["summary"]["gyro_z"]["scale_factor_std"] is None
    assert out["summary"]["gyro_z"]["runs"] == 1
    rot = _rotating(tmp_path / "rot.csv")
    assert main(["calibrate", "accel", "rotating", str(rot), "--json"]) == 0
    out = _strict_json(capsys.readouterr().out)
    assert out["summary"]["accel_x"]["bias_std"] is None
    assert out["summary"]["accel_z"]["scale_factor_mean"] is None  # along the rotation axis


def test_calibrate_output_of_one_run_warns_about_bias_sigma(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cal.toml"
    csv = _gyro_table(tmp_path / "g.csv")
    assert main(["calibrate", "gyro", str(csv), "--output", str(out)]) == 0
    assert "gyro_z: 1 run(s) give no run-to-run bias std" in capsys.readouterr().err
    assert load(out).axis("gyro_z").bias_sigma == 0.0
    assert main(["calibrate", "gyro", str(csv), "--ddof", "0", "--output", str(out)]) == 0
    assert "1 run(s) give no run-to-run bias std" in capsys.readouterr().err  # std 0 of one
    two = [str(csv), str(_gyro_table(tmp_path / "g2.csv", seed=1))]
    assert main(["calibrate", "gyro", *two, "--output", str(out)]) == 0
    assert "run-to-run" not in capsys.readouterr().err
    assert load(out).axis("gyro_z").bias_sigma > 0.0


# --- 3: units -----------------------------------------------------------------------------


def test_calibrate_gyro_in_deg_s_is_refused_naming_the_unit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A deg/s column read as rad/s gave a 5600 % scale factor, rc 0, and wrote it."""
    csv = _gyro_table(tmp_path / "deg.csv", scale=180 / math.pi)
    out = tmp_path / "cal.toml"
    assert main(["calibrate", "gyro", str(csv), "--output", str(out)]) == 2
    err = _error_line(capsys.readouterr().err, "calibrate")
    assert f"{csv}: gyro_z: scale factor +5" in err
    assert "use --unit deg/s" in err
    assert not out.exists()
    assert main(["calibrate", "gyro", str(csv), "--unit", "deg/s", "--json"]) == 0
    s = _strict_json(capsys.readouterr().out)["summary"]["gyro_z"]
    assert s["scale_factor_mean"] == pytest.approx(-0.004, abs=1e-4)


@pytest.mark.parametrize(("scale", "unit"), [(1 / 9.80665, "g"), (1000 / 9.80665, "mg")])
def test_calibrate_accel_in_g_or_mg_is_refused_naming_the_unit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], scale: float, unit: str
) -> None:
    csv = _static_positions(tmp_path / "s.csv", scale=scale)
    out = tmp_path / "cal.toml"
    assert main(["calibrate", "accel", "static", str(csv), "--output", str(out)]) == 2
    err = _error_line(capsys.readouterr().err, "calibrate")
    assert f"accel_x: scale factor {'-89' if unit == 'g' else '+1'}" in err
    assert f"use --unit {unit}" in err
    assert not out.exists()
    assert main(["calibrate", "accel", "static", str(csv), "--unit", unit, "--json"]) == 0
    s = _strict_json(capsys.readouterr().out)["summary"]["accel_x"]
    assert s["scale_factor_mean"] == pytest.approx(-0.001, abs=1e-4)


def test_calibrate_a_reversed_axis_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv = _gyro_table(tmp_path / "rev.csv", scale=-1.0)
    assert main(["calibrate", "gyro", str(csv)]) == 2
    err = _error_line(capsys.readouterr().err, "calibrate")
    assert "reads against its reference" in err


# --- 5 and 11: the rate of a recording, and loading warnings in the JSON ------------------


def test_model_rate_that_contradicts_a_recording_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--rate 100 on a 20 Hz recording silently replaced the measured rate."""
    mcap = _imu_mcap(tmp_path / "static.mcap", 4000)
    args = ["model", str(mcap), "--quiet", "--json", "--max-order", "4"]
    assert main([*args, "--rate", "100"]) == 2
    err = _error_line(capsys.readouterr().err, "model")
    assert "--rate 100 Hz disagrees with the recording's time stamps (20 Hz)" in err
    assert main([*args, "--rate", "20.1"]) == 0  # within 1 %: the nominal rate is used
    assert _strict_json(capsys.readouterr().out)["series"][0]["model_rate_hz"] == 20.1


def test_model_json_warnings_hold_the_loading_warnings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """They went to stderr only; the JSON's per-series warnings left them out."""
    mcap = _imu_mcap(tmp_path / "static.mcap", 4000, early=60)
    assert main(["model", str(mcap), "--quiet", "--json", "--max-order", "4"]) == 0
    captured = capsys.readouterr()
    warnings = _strict_json(captured.out)["series"][0]["warnings"]
    assert any("60 IMU samples stamped below PPS_LOCKED" in w for w in warnings)
    assert captured.err.count("60 IMU samples") == 1
    csv = tmp_path / "two.csv"
    t = np.arange(4000) / RATE
    data = np.column_stack([t, white(1e-3, RATE, 4000, 1), white(1e-3, RATE, 4000, 2)])
    np.savetxt(csv, data, delimiter=",", header="time,accel_x,accel_y", comments="")
    assert main(["model", str(csv), "--rate", "100", "--quiet", "--json", "--max-order", "4"]) == 0
    captured = capsys.readouterr()
    for series in _strict_json(captured.out)["series"]:
        assert any("--rate 100 Hz disagrees with the time column" in w for w in series["warnings"])
    assert captured.err.count("disagrees") == 1  # once per file, not once per column


def test_model_triad_unit_warning_is_in_the_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv = tmp_path / "g.csv"
    n = 4000
    cols = [white(1e-4, RATE, n, k) + m for k, m in enumerate((0.01, 0.02, -1.0))]
    np.savetxt(csv, np.column_stack(cols), delimiter=",", header="accel_x,accel_y,accel_z")
    csv.write_text(csv.read_text().removeprefix("# "))
    assert main(["model", str(csv), "--rate", "20", "--quiet", "--json", "--max-order", "4"]) == 0
    for series in _strict_json(capsys.readouterr().out)["series"]:
        assert any("use --unit g" in w for w in series["warnings"])


# --- 6: tracebacks --------------------------------------------------------------------------


def test_calibrate_bad_input_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mcap = _imu_mcap(tmp_path / "static.mcap", 400)
    binary = tmp_path / "binary.csv"
    binary.write_bytes(mcap.read_bytes())
    turn = tmp_path / "turn.csv"
    heading = np.radians(np.arange(0, 360, 3.0))
    xy = np.column_stack([480 * np.cos(heading), -520 * np.sin(heading)])
    np.savetxt(turn, xy, delimiter=",", header="x,y", comments="")
    table = str(_gyro_table(tmp_path / "g.csv"))
    cases = [
        (["accel", "static", str(mcap)], "a recording has none"),
        (["gyro", str(binary)], "not a text CSV (not UTF-8)"),
        (["compass", str(binary)], "not a text CSV (not UTF-8)"),
        (["compass", str(turn), "--lat", "51", "--lon", "-114", "--date", "2026-13-01"], "--date"),
        (["gyro", table, "--start", "abc"], "--start 'abc': expected seconds"),
        (["gyro", table, "--start", "nan"], "--start 'nan': expected seconds"),
        (["gyro", table, "--start", "auto", "--settle", "0", "--sample", "0"], "sample window"),
        (["gyro", table, "--settle", "-1"], "settle time must be >= 0 s"),
        (["gyro", table, "--ddof", "2"], "--ddof 2"),
        (["gyro", table, "--base", str(binary), "--output", str(tmp_path / "o.toml")], "UTF-8"),
    ]
    for args, message in cases:
        assert main(["calibrate", *args]) == 2, args
        assert message in _error_line(capsys.readouterr().err, "calibrate"), args


def test_model_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)))
    header_only = tmp_path / "header.csv"
    header_only.write_text("time,accel_x\n")
    ok = tmp_path / "ok.csv"
    np.savetxt(ok, white(1e-3, RATE, 1000, 1), header="accel_x", comments="")
    cases = [
        ([str(binary)], "not a text CSV (not UTF-8)"),
        ([str(header_only)], "no data rows"),  # numpy's UserWarning printed a line first
        ([str(ok), "--rate", "-20"], "--rate must be a positive number"),
        ([str(ok), "--rate", "20", "--warmup", "5000"], "is longer than the record (1000 samples"),
    ]
    for args, message in cases:
        assert main(["model", *args, "--quiet"]) == 2, args
        assert message in _error_line(capsys.readouterr().err, "model"), args


def test_model_sensor_model_with_no_sensor_axis_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """It wrote a file with only [meta] and returned 0."""
    csv = tmp_path / "ax.csv"
    np.savetxt(csv, white(1e-3, RATE, 1000, 1), header="ax", comments="")
    out = tmp_path / "ax.toml"
    assert main(["model", str(csv), "--rate", "20", "--quiet", "--sensor-model", str(out)]) == 2
    err = _error_line(capsys.readouterr().err, "model")
    assert "no series is named like a sensor axis" in err and "(series: ax)" in err
    assert not out.exists()


# --- 10: a rotating table that did not rotate ----------------------------------------------


def test_rotating_table_that_did_not_rotate_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Every axis came out "bias only", and gravity (-1000 mg on accel_z) was the bias."""
    csv = _rotating(tmp_path / "still.csv", rate_deg_s=0.0)
    assert main(["calibrate", "accel", "rotating", str(csv)]) == 2
    err = _error_line(capsys.readouterr().err, "calibrate")
    assert f"{csv}: no axis swings by 0.1 g" in err and "the table did not rotate" in err


# --- low: static positions ---------------------------------------------------------------


def test_static_positions_ignore_time_and_accept_a_bom(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Positions logged one by one restart their time column; Excel writes a BOM."""
    csv = _static_positions(tmp_path / "timed.csv", time=True)
    csv.write_text("\ufeff" + csv.read_text(), encoding="utf-8")
    assert main(["calibrate", "accel", "static", str(csv), "--json"]) == 0
    run = _strict_json(capsys.readouterr().out)["runs"][0]
    assert run["positions"] == 6
    assert run["axes"]["accel_y"]["scale_factor"] == pytest.approx(-0.001, abs=1e-4)


def test_static_errors_name_the_file_axis_and_column(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    head = "accel_x,accel_y,accel_z,ref_x,ref_y,ref_z\n"
    one = tmp_path / "one.csv"
    one.write_text(head + "9.8,0,0,1,0,0\n" * 5)
    assert main(["calibrate", "accel", "static", str(one)]) == 2
    err = _error_line(capsys.readouterr().err, "calibrate")
    assert f"{one}: 1 position(s): bias and scale factor need at least two" in err
    x_only = tmp_path / "x_only.csv"  # +x and -x: accel_y and accel_z see 0 g both times
    x_only.write_text(head + "9.8,0,0,1,0,0\n-9.8,0,0,-1,0,0\n")
    assert main(["calibrate", "accel", "static", str(x_only)]) == 2
    err = _error_line(capsys.readouterr().err, "calibrate")
    assert f"{x_only}: accel_y: least squares: the positions/rates do not separate" in err
    nan = _static_positions(tmp_path / "nan.csv")
    lines = nan.read_text().splitlines()
    lines[7] = ",".join([*lines[7].split(",")[:4], "nan", "0"])  # ref_y
    nan.write_text("\n".join(lines) + "\n")
    assert main(["calibrate", "accel", "static", str(nan)]) == 2
    err = _error_line(capsys.readouterr().err, "calibrate")
    assert f"{nan}: column ref_y: 1 NaN or infinite values (first in data row 7)" in err
