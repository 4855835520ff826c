"""``memsnav import`` on the real drive0708-part1 dataset."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from daemon.config import parse_config
from drivers.records import GpsFix, ImuSample, TruthState
from drivers.tables import ConfigError
from fusion.pose import Pose
from memsnav.cli import main
from recorder.reader import read_messages
from replay.importer import ImportConfig, compose_rpy, load_import_config, recorded_config_text
from tests.support.shared import drive0708


def import_drive0708(out: Path, *extra: str, gnss: str = "csv") -> int:
    """``memsnav import`` of drive0708-part1 (GNSS from the CSV or from the .pos file)."""
    data = drive0708()
    if gnss == "csv":
        solution = ["--gnss-csv", str(data / "gnss_rtk.csv")]
    else:
        solution = ["--rtklib-pos", str(data / "raw" / "gnss_1934_sf.pos")]
    return main(
        ["import", "--json", "--imu-csv", str(data / "imu.csv"), *solution, *extra, "-o", str(out)]
    )


def _messages(path: Path) -> dict[str, list[object]]:
    out: dict[str, list[object]] = {}
    for m in read_messages(path):
        out.setdefault(m.topic, []).append(m.record)
    return out


def test_import_csv_gives_imu_gps_and_truth(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "drive.mcap"
    assert import_drive0708(out) == 0
    summary = json.loads(capsys.readouterr().out)
    # 29,657 rows, of which about 2 % repeat the previous row exactly (README)
    assert 29_657 - summary["imu_duplicates_skipped"] == summary["imu_samples"]
    assert 0.01 < summary["imu_duplicates_skipped"] / 29_657 < 0.03
    assert summary["imu_out_of_order_skipped"] == summary["gnss_out_of_order_skipped"] == 0
    # 1,200 epochs (README), of which the first 3.4 s come before the IMU's first sample
    assert summary["gnss_outside_imu_skipped"] == 14
    epochs = 1200 - 14
    assert summary["gps_fixes"] == summary["truth_states"] == epochs
    msgs = _messages(out)
    imu = [r for r in msgs["/imu/imu"] if isinstance(r, ImuSample)]
    fixes = [r for r in msgs["/gps/fix"] if isinstance(r, GpsFix)]
    truth = [r for r in msgs["/truth"] if isinstance(r, TruthState)]
    assert len(imu) == summary["imu_samples"] and len(fixes) == len(truth) == epochs
    assert imu[0].stamp.time_ns is not None and imu[-1].stamp.time_ns is not None
    assert all(imu[0].stamp.time_ns <= f.stamp.time_ns <= imu[-1].stamp.time_ns for f in fixes)
    # the GNSS solution is both the GPS input and the truth
    for fix, state in zip(fixes, truth, strict=True):
        assert fix.stamp.time_ns == state.time_ns
        assert fix.lat_rad == state.lat_rad and fix.lon_rad == state.lon_rad
    # time order, and the 100 Hz IMU spans the drive
    times = [r.stamp.time_ns for r in imu]
    assert all(b > a for a, b in itertools.pairwise(times))
    assert (times[-1] - times[0]) / 1e9 == pytest.approx(300, abs=5)
    # mounted into the body frame (forward-right-down): at the standstill at the start,
    # specific force points up (-g on the down axis) and the car is nearly level forward
    still = [r for r in imu if r.stamp.time_ns is not None and r.stamp.time_ns < times[0] + 30e9]
    f = np.mean([[r.accel_x, r.accel_y, r.accel_z] for r in still], axis=0)
    assert f[2] == pytest.approx(-9.9, abs=0.15)
    assert abs(f[0]) < 0.1 and abs(f[1]) < 0.5


def test_import_rtklib_pos_matches_the_csv(tmp_path: Path) -> None:
    a, b = tmp_path / "csv.mcap", tmp_path / "pos.mcap"
    assert import_drive0708(a) == 0
    assert import_drive0708(b, gnss="pos") == 0
    ta = [r for r in _messages(a)["/truth"] if isinstance(r, TruthState)]
    tb = [r for r in _messages(b)["/truth"] if isinstance(r, TruthState)]
    assert len(ta) == len(tb) == 1200 - 14  # the epochs before the first IMU sample left out
    for x, y in zip(ta, tb, strict=True):
        assert abs(x.time_ns - y.time_ns) < 2_000_000
        assert abs(x.lat_rad - y.lat_rad) < math.radians(1e-7)


def test_import_config_is_strict_and_applies(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert load_import_config(None) == (ImportConfig(), {})
    cfg = tmp_path / "import.toml"
    cfg.write_text(
        "[import]\nmounting_rpy_deg = []\nimu_time_offset_s = 0.5\n"
        '[filter]\nmodel_set = "full"\n[filter.standstill]\nfactor = 3.0\n'
    )
    config, filter_table = load_import_config(cfg)
    assert config.mounting is None and config.imu_time_offset_s == 0.5
    text = recorded_config_text(config, filter_table)
    recorded = parse_config(text)
    assert recorded.filter.model_set == "full" and recorded.filter.standstill.factor == 3.0
    assert recorded.daemon.sensor_model == "icm45686-drive0708"
    cfg.write_text("[import]\nmountin = []\n")
    with pytest.raises(ConfigError, match=r"import\.mountin"):
        load_import_config(cfg)
    cfg.write_text('[filter]\nmodel = "x"\n')
    with pytest.raises(ConfigError, match=r"filter\.model: unknown key"):
        recorded_config_text(ImportConfig(), load_import_config(cfg)[1])
    cfg.write_text("[import]\nmountin = []\n")
    rc = import_drive0708(tmp_path / "x.mcap", "--config", str(cfg))
    assert rc == 2
    assert "import.mountin: unknown key" in capsys.readouterr().err


def test_compose_rpy() -> None:
    assert compose_rpy((10.0, 0.0, 0.0), (0.0, 0.0, 0.0)) == pytest.approx((10.0, 0.0, 0.0))
    assert compose_rpy((0.0, 0.0, 30.0), (0.0, 0.0, 40.0)) == pytest.approx((0.0, 0.0, 70.0))
    # drive0708: the upside-down, turned-around sensor first, then the small tilt
    roll, pitch, yaw = compose_rpy((180.0, 0.0, 180.0), (0.0, -6.79, 5.35))
    assert abs(roll) == pytest.approx(180.0) and pitch == pytest.approx(6.79)
    assert yaw == pytest.approx(-174.65)


def test_a_drive_cut_while_moving_is_navigated_from_its_start(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """drive0708 from 60 s on (moving, the first stop 140 s later): the filter starts on
    the move, not at that stop, and `full` keeps its accuracy."""
    data = drive0708()
    cut: dict[str, Path] = {}
    for name in ("imu.csv", "gnss_rtk.csv"):
        lines = (data / name).read_text().splitlines()
        start = float(lines[1].split(",")[1]) + 60.0
        kept = [row for row in lines[1:] if float(row.split(",")[1]) >= start]
        cut[name] = tmp_path / name
        cut[name].write_text("\n".join([lines[0], *kept]) + "\n")
    drive, replayed = tmp_path / "moving.mcap", tmp_path / "replayed.mcap"
    args = ["--imu-csv", str(cut["imu.csv"]), "--gnss-csv", str(cut["gnss_rtk.csv"])]
    assert main(["import", "--json", *args, "-o", str(drive)]) == 0
    assert main(["replay", str(drive), "--decoded", "-o", str(replayed)]) == 0
    messages = _messages(replayed)
    first_fix = messages["/gps/fix"][0]
    first_pose = messages["/pose"][0]
    assert isinstance(first_fix, GpsFix) and first_fix.time_utc_ns is not None
    assert isinstance(first_pose, Pose)
    assert (first_pose.time_ns - first_fix.time_utc_ns) * 1e-9 < 15.0
    capsys.readouterr()
    assert main(["evaluate", str(drive), "--models", "full", "--intervals", "1,10", "--json"]) == 0
    results = {r["interval_s"]: r for r in json.loads(capsys.readouterr().out)["results"]}
    assert results[1]["rms_h_m"] < 0.5 and results[10]["rms_h_m"] < 3.0
    assert results[1]["coverage"] > 0.9
    # waiting for the first stop instead (as before init_in_motion): the table says so
    waiting = tmp_path / "import.toml"
    waiting.write_text("[filter]\ninit_in_motion = false\n")
    late = tmp_path / "late.mcap"
    assert main(["import", "--json", *args, "--config", str(waiting), "-o", str(late)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(late), "--models", "full", "--intervals", "1", "--quiet"]) == 0
    note = capsys.readouterr().out.splitlines()[-1]
    assert note.startswith("note: full at 1 s has an estimate at ") and "started late" in note
    assert int(note.split("at ")[2].split("%")[0]) < 50


def test_a_gnss_solution_longer_than_the_imu_log_is_trimmed_to_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The GNSS of the whole drive with the IMU of its second part: the epochs before the
    IMU's first sample are left out, so the evaluation does not count them as epochs the
    filter missed (71 % coverage and a "started late" note before)."""
    data = drive0708()
    lines = (data / "imu.csv").read_text().splitlines()
    start = float(lines[1].split(",")[1]) + 100.0
    imu = tmp_path / "imu.csv"
    imu.write_text(
        "\n".join([lines[0], *[r for r in lines[1:] if float(r.split(",")[1]) >= start]])
    )
    out = tmp_path / "part.mcap"
    args = ["--imu-csv", str(imu), "--gnss-csv", str(data / "gnss_rtk.csv"), "-o", str(out)]
    assert main(["import", "--json", *args]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert 400 < summary["gnss_outside_imu_skipped"] < 420  # 100 s + 3.4 s at 4 Hz
    assert summary["gps_fixes"] == 1200 - summary["gnss_outside_imu_skipped"]
    assert main(["evaluate", str(out), "--models", "full", "--intervals", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["results"][0]["coverage"] > 0.9 and result["notes"] == []  # 71 % before


def test_swapped_files_write_nothing_and_keep_the_old_output(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "drive.mcap"
    assert import_drive0708(out) == 0
    good = out.read_bytes()
    capsys.readouterr()
    data = drive0708()
    swapped = ["--imu-csv", str(data / "gnss_rtk.csv"), "--gnss-csv", str(data / "imu.csv")]
    assert main(["import", "--json", *swapped, "-o", str(out)]) == 2
    summary = json.loads(capsys.readouterr().out)
    assert summary["written"] is False and summary["imu_samples"] == 0
    assert any("unexpected header" in e for e in summary["errors"])
    assert out.read_bytes() == good  # the earlier import is not lost
    assert sorted(p.name for p in tmp_path.iterdir()) == ["drive.mcap"]
