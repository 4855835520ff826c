"""The daemon's strict TOML configuration and `memsnav check-config`."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import pytest

from daemon.config import (
    Config,
    DaemonConfig,
    DeviceConfig,
    MqttConfig,
    PpsConfig,
    load_config,
    parse_config,
)
from daemon.timebase import TimebaseConfig
from drivers.tables import ConfigError
from fusion.config import FilterConfig, StandstillConfig
from recorder.config import RecorderConfig

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "systemd" / "memsnav.example.toml"

MINIMAL = """
[devices.imu]
protocol = "rga300ca"
port = "/dev/navimu"
baud = 38400
"""


def test_example_config_is_valid() -> None:
    config = load_config(EXAMPLE)
    assert set(config.devices) == {"imu", "gps", "compass"}
    assert config.devices["imu"].startup_commands() == [b"C"]
    assert config.pps.source == "kernel"
    assert config.filter.model_set == "paper-ar"


def test_example_documents_every_key() -> None:
    """Every key of every table, [filter] and [recorder] included (keep it in step)."""
    text = EXAMPLE.read_text()
    tables = (
        DaemonConfig, DeviceConfig, PpsConfig, TimebaseConfig, MqttConfig,
        FilterConfig, StandstillConfig, RecorderConfig,
    )  # fmt: skip
    for cls in tables:
        for f in dataclasses.fields(cls):
            pattern = {
                "options": r"^\[devices\.\w+\.options\]",
                "standstill": r"^# \[filter\.standstill\]",
            }.get(f.name, rf"^#? ?{f.name} = ")
            assert re.search(pattern, text, re.M), f"{cls.__name__}.{f.name}"


def test_defaults_apply() -> None:
    config = parse_config(MINIMAL)
    assert isinstance(config, Config)
    assert config.mqtt.port == 1883 and config.pps.source == "none"


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        ("[daemon]\nvehicel = 'x'\n", "daemon.vehicel: unknown key"),
        ("[mqtt]\nport = 'high'\n", "mqtt.port: expected an integer"),
        ("[mqtt]\nqos = 3\n", "mqtt.qos: 3 is out of range (0 to 2)"),
        ("[filter]\nmodel_set = 'paper-xx'\n", "filter.model_set"),
        ("[recorder]\ncompression = 'gzip'\n", "recorder.compression"),
        ("[timebase]\nwindow = 1\n", "timebase.window: 1 is out of range (2 to"),
        ("[pps]\nsource = 'gpio'\n", "pps.source"),
        ("[devices.imu.options]\nvariant = 'x'\n", "devices.imu.options"),
        ("[devices.gps]\nprotocol = 'nmea'\nport = '/dev/x'\n", "devices.gps.baud: required"),
        ("[devices.gps]\nprotocol = 'ubx'\nport = '/dev/x'\nbaud = 9600\n", "devices.gps.protocol"),
        ("[mqttt]\n", "mqttt: unknown table"),
        # values that passed once and then broke the running daemon
        ("[mqtt]\ntopic_prefix = 'fleet/+'\n", "mqtt.topic_prefix: must be"),
        ("[mqtt]\ntopic_prefix = ''\n", "mqtt.topic_prefix: must be"),
        ("[mqtt]\nreconnect_s = 0\n", "mqtt.reconnect_s: 0.0 is out of range (0.1 to 3600)"),
        ("[mqtt]\nkeepalive_s = -5\n", "mqtt.keepalive_s: -5 is out of range (0 to 65535)"),
        ("[daemon]\nhealthy_imu_age_s = -1\n", "daemon.healthy_imu_age_s: -1.0 is out of range"),
        ("[daemon]\nstop_timeout_s = 0\n", "daemon.stop_timeout_s: 0.0 is out of range"),
        ("[pps]\ntimeout_s = -5\n", "pps.timeout_s: -5.0 is out of range"),
    ],
)
def test_offending_key_is_named(extra: str, named: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_config(MINIMAL + extra, "car.toml")
    assert str(info.value).startswith("car.toml: ")
    assert named in str(info.value)


def test_check_config_command(tmp_path: Path) -> None:
    # the example as installed: its log directory exists (install.sh makes it)
    example = tmp_path / "memsnav.toml"
    example.write_text(EXAMPLE.read_text().replace("/var/log/memsnav/", f"{tmp_path}/"))
    good = subprocess.run(
        [sys.executable, "-m", "memsnav", "check-config", str(example)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert good.returncode == 0, good.stderr
    assert "valid" in good.stdout
    # the devices are not plugged in here: said, and still valid (the daemon waits for them)
    assert "devices.imu.port: /dev/navimu does not exist (yet)" in good.stderr
    bad_path = tmp_path / "bad.toml"
    bad_path.write_text(MINIMAL + "[devices.imu.extra]\n")
    bad = subprocess.run(
        [sys.executable, "-m", "memsnav", "check-config", str(bad_path)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert bad.returncode == 1
    assert "devices.imu.extra: unknown key" in bad.stderr


BAD_AR_MODEL = '[axes.accel_x]\nunit = "m/s^2"\nkind = "ar"\n'  # kind ar, no coefficients
# what `memsnav calibrate accel|gyro --output` writes: no noise model yet
CALIBRATION_ONLY = (
    "".join(f'[axes.{a}]\nunit = "m/s^2"\nbias = 0.02\n' for a in ("accel_x", "accel_y", "accel_z"))
    + '[axes.gyro_z]\nunit = "rad/s"\nbias = 0.005\n'
)


@pytest.mark.parametrize(
    ("model_text", "model_set", "named"),
    [
        (None, "paper-ar", "cannot read it (No such file or directory)"),
        (BAD_AR_MODEL, "paper-ar", "axes.accel_x: kind ar needs ar_coefficients"),
        ('[axes.gyro_z]\nunit = "rad/s"\n', "paper-rc", "sensor model has no axis 'accel_x'"),
        (CALIBRATION_ONLY, "paper-ar", "accel_x: the model set needs ar_coefficients"),
        (CALIBRATION_ONLY, "paper-gm", "accel_x: the model set needs gm_sigma"),
        ("[axes.accel_x\n", "paper-ar", "at line 1"),  # not TOML
    ],
)
def test_check_config_loads_the_sensor_model_as_the_daemon_does(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    model_text: str | None,
    model_set: str,
    named: str,
) -> None:
    """check-config said "valid" for a sensor model the daemon would refuse at start."""
    from memsnav.cli import main

    model = tmp_path / "model.toml"
    if model_text is not None:
        model.write_text(model_text)
    config = tmp_path / "car.toml"
    daemon = f'[daemon]\nsensor_model = "{model}"\n'
    config.write_text(daemon + MINIMAL + f'[filter]\nmodel_set = "{model_set}"\n')
    assert main(["check-config", str(config)]) == 1
    err = _invalid(capsys.readouterr().err)
    assert err.startswith(f"invalid: {config}: daemon.sensor_model = '{model}': ")
    assert named in err
    assert len(err.splitlines()) == 1  # one line, no traceback
    # the same file without the filter: the daemon does not load the model then
    config.write_text(daemon.replace("[daemon]\n", "[daemon]\nrun_filter = false\n") + MINIMAL)
    assert main(["check-config", str(config)]) == 0
    assert "sensor model: not loaded" in capsys.readouterr().out


def test_check_config_accepts_a_shipped_and_a_complete_model(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from memsnav.cli import main

    shipped = REPO / "fusion" / "models" / "rga300ca-paper.toml"
    for name in ("rga300ca-paper", str(shipped)):
        config = tmp_path / "car.toml"
        config.write_text(f'[daemon]\nsensor_model = "{name}"\n' + MINIMAL)
        assert main(["check-config", str(config)]) == 0
        assert f"sensor model: {name}" in capsys.readouterr().out
    config.write_text('[daemon]\nsensor_model = "rga300ca-papr"\n' + MINIMAL)
    assert main(["check-config", str(config)]) == 1
    assert "no shipped sensor model 'rga300ca-papr'" in capsys.readouterr().err


def _invalid(err: str) -> str:
    """The error lines of check-config's stderr (the absent /dev/navimu is a warning)."""
    return "".join(line for line in err.splitlines(keepends=True) if not line.startswith("warn"))


def test_the_daemon_refuses_a_bad_sensor_model_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from memsnav.cli import main

    config = tmp_path / "car.toml"
    missing = tmp_path / "nowhere.toml"
    config.write_text(f'[daemon]\nsensor_model = "{missing}"\n' + MINIMAL)
    assert main(["run", "--config", str(config)]) == 2  # was a FileNotFoundError traceback
    err = _invalid(capsys.readouterr().err)
    assert (
        err == f"memsnav run: {config}: daemon.sensor_model = '{missing}': cannot read it "
        "(No such file or directory)\n"
    )


def test_credentials_over_plain_tcp_are_a_warning_and_require_tls_refuses_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from memsnav.cli import main

    secret = tmp_path / "mqtt.password"
    secret.write_text("s3cret\n")
    config = tmp_path / "car.toml"
    mqtt = f'[mqtt]\nhost = "broker.fleet.example"\nusername = "car"\npassword_file = "{secret}"\n'
    config.write_text(MINIMAL + mqtt)
    assert main(["check-config", str(config)]) == 0  # valid, but said
    err = capsys.readouterr().err
    assert "mqtt: the username and password go to broker.fleet.example over plain TCP" in err
    assert "s3cret" not in err
    config.write_text(MINIMAL + mqtt + "require_tls = true\n")
    assert main(["check-config", str(config)]) == 1
    assert "mqtt.require_tls: true, but tls = false" in capsys.readouterr().err
    config.write_text(MINIMAL + mqtt + "require_tls = true\ntls = true\n")
    assert main(["check-config", str(config)]) == 0
    assert "plain TCP" not in capsys.readouterr().err
    # on this machine (loopback) the credentials do not cross a network: no warning
    config.write_text(MINIMAL + mqtt.replace("broker.fleet.example", "127.0.0.1"))
    assert main(["check-config", str(config)]) == 0
    assert "plain TCP" not in capsys.readouterr().err


@pytest.mark.parametrize(
    ("content", "named"),
    [
        (b"", "mqtt.key_password_file: {path} is empty"),
        (b"one\ntwo\n", "holds more than one line"),
        (b"\xff\xfe", "not UTF-8 text (byte 0)"),
    ],
)
def test_a_secret_file_is_checked_without_showing_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes, named: str
) -> None:
    from memsnav.cli import main

    path = tmp_path / "key.password"
    path.write_bytes(content)
    config = tmp_path / "car.toml"
    config.write_text(MINIMAL + f'[mqtt]\ntls = true\nkey_password_file = "{path}"\n')
    assert main(["check-config", str(config)]) == 1
    err = _invalid(capsys.readouterr().err)
    assert named.replace("{path}", str(path)) in err and len(err.splitlines()) == 1
    assert "two" not in err


def test_what_check_config_and_run_read_is_bounded(tmp_path: Path) -> None:
    # /dev/zero as a config or a sensor model: was read until memory ran out
    with pytest.raises(ConfigError, match="larger than 1048576 bytes"):
        load_config("/dev/zero")
    from daemon.preflight import sensor_model_problem

    config = parse_config('[daemon]\nsensor_model = "/dev/zero"\n' + MINIMAL)
    assert "not a sensor model file" in (sensor_model_problem(config) or "")
