"""``memsnav model`` and ``memsnav calibrate`` end to end: CSV and MCAP in, JSON, report,
sensor-model file out, and the filter loading that file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from calibration.accel import PAPER_GRAVITY
from calibration.gyro import paper_schedule_deg_s
from drivers.records import ImuSample, ImuVariant, MagneticField, Stamp
from fusion.config import FilterConfig
from fusion.navigator import Navigator
from fusion.sensor_model import load
from memsnav.cli import main
from recorder.writer import write_file
from tests.calibration.synth import PAPER_SIGN_AR4, ar_process, gauss_markov, white

RATE = 20.0
N = 12_000  # 10 minutes at 20 Hz


def _static_csv(path: Path) -> Path:
    t = np.arange(N) / RATE
    ax = ar_process(PAPER_SIGN_AR4, 0.003, N, seed=1) + 0.02
    ay = ar_process(PAPER_SIGN_AR4, 0.003, N, seed=2) - 0.01
    gz = white(2e-4, RATE, N, seed=3) + 0.005
    np.savetxt(
        path,
        np.column_stack([t, ax, ay, gz]),
        delimiter=",",
        header="time,accel_x,accel_y,gyro_z",
        comments="",
    )
    return path


def test_model_json_layout(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = _static_csv(tmp_path / "static.csv")
    assert main(["model", str(csv), "--json", "--max-order", "10"]) == 0
    out = json.loads(capsys.readouterr().out)
    names = [s["name"] for s in out["series"]]
    assert names == ["accel_x", "accel_y", "gyro_z"]
    for s in out["series"]:
        ar = s["ar"]
        assert set(ar) >= {
            "method",
            "order",
            "coefficients",
            "noise_variance",
            "residual_variance_by_order",
            "order_by",
        }
        assert set(ar["order_by"]) == {"residual", "fpe", "aic", "mdl"}
        assert len(ar["coefficients"]) == ar["order"]
        assert len(ar["residual_variance_by_order"]) == 11
        assert set(s["gauss_markov"]) >= {"sigma", "beta_per_s"}
        assert "0.664" in s["allan"]["convention"]
        assert s["model_rate_hz"] == pytest.approx(RATE)
    accel = out["series"][0]
    assert accel["ar"]["method"] == "burg"
    assert accel["ar"]["order"] == 4
    np.testing.assert_allclose(accel["ar"]["coefficients"], PAPER_SIGN_AR4, atol=0.05)
    gyro = out["series"][2]
    assert gyro["ar"]["order"] == 0  # white, like the paper's gyro
    assert gyro["allan"]["white_noise_density"] == pytest.approx(2e-4, rel=0.15)


def test_model_column_rate_and_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "x.csv"
    x = ar_process(PAPER_SIGN_AR4, 0.3, N, seed=5)
    np.savetxt(csv, np.column_stack([x, x * 2]), delimiter=",", header="accel_x,other", comments="")
    report = tmp_path / "report"
    code = main(
        [
            "model",
            str(csv),
            "--column",
            "accel_x",
            "--rate",
            "20",
            "--report",
            str(report),
            "--method",
            "yule-walker",
        ]
    )
    assert code == 0
    captured = capsys.readouterr()
    assert "AR yule-walker order 4" in captured.out
    assert "[memsnav model]" not in captured.err  # progress: on a terminal only
    for name in ("autocorrelation", "residual_variance", "allan", "psd"):
        png = report / f"accel_x_{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = (report / "summary.md").read_text()
    assert "## accel_x [m/s^2]" in summary
    assert "0.664" in summary


def test_sensor_model_is_loaded_by_the_filter(tmp_path: Path) -> None:
    csv = _static_csv(tmp_path / "static.csv")
    out = tmp_path / "model.toml"
    assert main(["model", str(csv), "--sensor-model", str(out), "--quiet", "--max-order", "8"]) == 0
    model = load(out)
    ax = model.axis("accel_x")
    assert ax.kind == "ar"
    assert ax.unit == "m/s^2"
    assert len(ax.ar_coefficients) == 4
    assert ax.ar_rate_hz == pytest.approx(RATE)
    assert model.axis("gyro_z").kind == "white"
    for model_set in ("paper-ar", "paper-gm"):
        nav = Navigator(FilterConfig(model_set=model_set), model)
        assert nav.pose() is None  # built, waiting for data


def test_calibrate_then_model_merges(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # static six-position accelerometer run with Table 2-like errors
    rng = np.random.default_rng(1)
    refs = np.repeat(
        np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]]),
        50,
        axis=0,
    )
    bias = np.array([0.0235, 0.0238, 0.0205])
    sf = np.array([-0.00093, -0.001284, -0.000962])
    runs = []
    for k in range(3):
        meas = (
            (1 + sf) * refs * PAPER_GRAVITY + bias * (1 + 0.1 * k) + rng.normal(0, 1e-3, refs.shape)
        )
        path = tmp_path / f"run{k}.csv"
        np.savetxt(
            path,
            np.column_stack([meas, refs]),
            delimiter=",",
            header="accel_x,accel_y,accel_z,ref_x,ref_y,ref_z",
            comments="",
        )
        runs.append(str(path))
    cal = tmp_path / "cal.toml"
    assert main(["calibrate", "accel", "static", *runs, "--output", str(cal)]) == 0
    table = capsys.readouterr().out
    assert "| **Mean** |" in table and "Bias[mg]" in table
    loaded = load(cal)
    assert loaded.axis("accel_x").bias == pytest.approx(bias[0] * 1.1, rel=0.01)
    assert loaded.axis("accel_x").scale_factor == pytest.approx(sf[0], abs=2e-5)
    assert loaded.axis("accel_x").bias_sigma == pytest.approx(bias[0] * 0.1, rel=0.1)
    # model over it: stochastic parameters join the calibration
    csv = _static_csv(tmp_path / "static.csv")
    out = tmp_path / "full.toml"
    assert main(["model", str(csv), "--base", str(cal), "--sensor-model", str(out), "--quiet"]) == 0
    full = load(out)
    assert full.axis("accel_x").bias == loaded.axis("accel_x").bias
    assert full.axis("accel_x").kind == "ar"
    assert full.axis("accel_z").bias == loaded.axis("accel_z").bias  # kept from the base


def test_calibrate_gyro_table3_layout(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rates = np.radians(paper_schedule_deg_s())
    t = np.arange(0, 33 * 20.0, 1 / RATE)
    step = (t // 20.0).astype(int)
    files = []
    for k in range(2):
        rng = np.random.default_rng(k)
        x = (1 - 0.004) * rates[step] + math.radians(0.28) + rng.normal(0, 1e-3, t.size)
        path = tmp_path / f"gyro{k}.csv"
        np.savetxt(path, np.column_stack([t, x]), delimiter=",", header="time,gyro_z", comments="")
        files.append(str(path))
    assert main(["calibrate", "gyro", *files, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["steps"] == 33
    s = out["summary"]["gyro_z"]
    assert math.degrees(s["bias_mean"]) == pytest.approx(0.28, abs=1e-3)
    assert s["scale_factor_mean"] == pytest.approx(-0.004, abs=1e-4)
    assert main(["calibrate", "gyro", *files]) == 0
    assert "| **St.D.** |" in capsys.readouterr().out


def test_model_reads_mcap(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    n = 6000
    gz = white(3e-4, RATE, n, seed=7)
    ax = ar_process(PAPER_SIGN_AR4, 0.003, n, seed=8)
    t0 = 1_800_000_000 * 10**9
    samples = [
        (
            "imu",
            ImuSample(
                Stamp(arrival_ns=i * 50_000_000, time_ns=t0 + i * 50_000_000),
                ImuVariant.SIMULATED,
                gyro_z=float(gz[i]),
                accel_x=float(ax[i]),
            ),
        )
        for i in range(n)
    ]
    path = tmp_path / "static.mcap"
    write_file(path, samples)
    assert main(["model", str(path), "--json", "--quiet", "--max-order", "8"]) == 0
    out = json.loads(capsys.readouterr().out)
    by_name = {s["name"]: s for s in out["series"]}
    assert set(by_name) == {"gyro_z", "accel_x"}  # axes the IMU does not send are left out
    assert by_name["gyro_z"]["input_rate_hz"] == pytest.approx(RATE)
    assert by_name["accel_x"]["ar"]["order"] == 4
    assert main(["model", str(path), "--topic", "/gps/fix", "--quiet"]) == 2
    assert "no ImuSample" in capsys.readouterr().err


def test_compass_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    heading = np.radians(np.arange(0, 360, 2.0))
    x = 40 + 1.1 * 500 * np.cos(heading)
    y = -25 - 0.9 * 500 * np.sin(heading)
    records = [
        ("compass", MagneticField(Stamp(arrival_ns=i * 125_000_000), int(a), int(b), 0))
        for i, (a, b) in enumerate(zip(x, y, strict=True))
    ]
    path = tmp_path / "turn.mcap"
    write_file(path, records)
    assert main(["calibrate", "compass", str(path), "--declination", "17.183", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    turn = out["turns"][0]
    assert turn["hard_iron"] == pytest.approx([40, -25], abs=1.0)
    assert out["declination"] == {
        "degrees_east": 17.183,
        "source": "config",
        "uncertainty_deg": None,
    }


@pytest.mark.parametrize(
    ("content", "args", "message"),
    [
        ("accel_x\n" + "1.0\n" * 500, ["--rate", "20"], "constant"),
        ("accel_x\n" + "0.1\n0.2\n" * 20, ["--rate", "20"], "too short"),
        ("accel_x\n" + "0.1\nnan\n" * 300, ["--rate", "20"], "NaN"),
        ("accel_x\n0.1\n", [], "give --rate"),
        ("accel_x\n0.1\n", ["--column", "gyro_q", "--rate", "20"], "no column 'gyro_q'"),
        ("accel_x\nabc\n", ["--rate", "20"], "not a numeric CSV"),
    ],
)
def test_model_bad_input_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, args: list[str], message: str
) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(content)
    assert main(["model", str(path), "--quiet", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("memsnav model: error:")
    assert message in err


def test_model_wrong_units_warn_and_convert(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "deg.csv"
    x = 2.0 + white(0.01, RATE, 4000, seed=1)  # a gyro logged in deg/s
    np.savetxt(path, x, header="gyro_z", comments="")
    assert main(["model", str(path), "--rate", "20", "--quiet", "--max-order", "4"]) == 0
    assert "--unit deg/s" in capsys.readouterr().err
    assert (
        main(
            [
                "model",
                str(path),
                "--rate",
                "20",
                "--quiet",
                "--max-order",
                "4",
                "--unit",
                "deg/s",
                "--json",
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert "--unit deg/s" not in captured.err
    assert json.loads(captured.out)["series"][0]["mean"] == pytest.approx(
        math.radians(2.0), rel=1e-3
    )


def test_model_averages_several_records(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    files = []
    for k in range(3):
        x = ar_process(PAPER_SIGN_AR4, 0.003, 8000, seed=40 + k)
        path = tmp_path / f"day{k}.csv"
        np.savetxt(path, x, header="accel_x", comments="")
        files.append(str(path))
    out_toml = tmp_path / "avg.toml"
    assert (
        main(
            [
                "model",
                *files,
                "--rate",
                "20",
                "--order",
                "4",
                "--json",
                "--quiet",
                "--max-order",
                "6",
                "--sensor-model",
                str(out_toml),
            ]
        )
        == 0
    )
    entry = json.loads(capsys.readouterr().out)["series"][0]
    assert entry["records"] == 3
    per = np.array([r["ar"]["coefficients"] for r in entry["per_record"]])
    np.testing.assert_allclose(entry["ar"]["coefficients"], per.mean(axis=0), rtol=1e-12)
    assert len(entry["ar"]["coefficients_std_over_records"]) == 4
    written = load(out_toml).axis("accel_x").ar_coefficients
    np.testing.assert_allclose(written, per.mean(axis=0), rtol=1e-12)


def test_calibrate_accel_rotating_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    t = np.arange(0, 90, 1 / RATE)
    w = math.radians(15.0)
    g = PAPER_GRAVITY
    data = np.column_stack(
        [
            t,
            0.999 * g * np.cos(w * t) + 0.02,
            1.001 * g * np.sin(w * t) - 0.01,
            np.full_like(t, 0.03) + np.random.default_rng(0).normal(0, 1e-3, t.size),
        ]
    )
    path = tmp_path / "rot.csv"
    np.savetxt(path, data, delimiter=",", header="time,accel_x,accel_y,accel_z", comments="")
    assert main(["calibrate", "accel", "rotating", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    run = out["runs"][0]
    assert run["rotation_rate_deg_s"] == pytest.approx(15.0, rel=1e-6)
    assert run["axes"]["accel_x"]["scale_factor"] == pytest.approx(-0.001, abs=1e-6)
    assert run["axes"]["accel_y"]["bias"] == pytest.approx(-0.01, abs=1e-6)
    assert run["axes"]["accel_z"]["scale_factor"] is None


def test_sensor_model_kind_gauss_markov(tmp_path: Path) -> None:
    csv = tmp_path / "gm.csv"
    x = gauss_markov(0.01, 0.5, RATE, N, seed=3) + white(1e-3, RATE, N, seed=4)
    np.savetxt(csv, x, header="accel_y", comments="")
    out = tmp_path / "gm.toml"
    args = ["model", str(csv), "--rate", "20", "--kind", "gauss-markov", "--quiet"]
    assert main([*args, "--sensor-model", str(out)]) == 0
    axis = load(out).axis("accel_y")
    assert axis.kind == "gauss-markov"
    assert axis.gm_sigma == pytest.approx(0.01, rel=0.3)
    assert axis.gm_beta_per_s == pytest.approx(0.5, rel=0.5)
    assert axis.noise_density == pytest.approx(1e-3, rel=0.3)


def test_compass_csv_with_wmm_declination(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    heading = np.radians(np.arange(0, 360, 3.0))
    xy = np.column_stack([10 + 480 * np.cos(heading), 5 - 520 * np.sin(heading)])
    path = tmp_path / "turn.csv"
    np.savetxt(path, xy, delimiter=",", header="x,y", comments="")
    args = ["calibrate", "compass", str(path), "--lat", "51.08", "--lon", "-114.13"]
    assert main([*args, "--date", "2026-12-13", "--json"]) == 0
    decl = json.loads(capsys.readouterr().out)["declination"]
    assert decl["source"] == "WMM-2025"
    assert 11.0 < decl["degrees_east"] < 16.0
    assert main([*args, "--date", "2008-06-01"]) == 2  # no WMM for the paper's year
    assert "life span" in capsys.readouterr().err


def test_model_end_keeps_the_first_seconds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv = _static_csv(tmp_path / "static.csv")
    args = ["model", str(csv), "--column", "gyro_z", "--quiet", "--json", "--max-order", "4"]
    assert main([*args, "--warmup", "60", "--end", "360"]) == 0
    entry = json.loads(capsys.readouterr().out)["series"][0]
    assert entry["samples"] == 300 * 20
    assert entry["warmup_s"] == pytest.approx(60.0)
