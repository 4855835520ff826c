"""``memsnav evaluate``: bad input is an error message and exit code 2, not a traceback."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from drivers.records import ImuSample, ImuVariant, Stamp, TimeQuality
from fusion import navigator
from fusion.magnetic import MagneticModelError
from memsnav.cli import main
from recorder.writer import write_file
from replay.source import metadata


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
        (["--raw"], "no raw device channels to evaluate"),  # decoded channels only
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


def test_a_config_asking_for_the_magnetic_model_is_evaluated(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`declination_deg = "wmm"` (the example vehicle config's): evaluate asks the magnetic
    model at the first fix, as the daemon and the replay do (it used to stop with "no
    magnetic model"); the simulator drew its compass with that same declination."""
    drive = tmp_path / "drive.mcap"
    assert main(["simulate", "-o", str(drive), "--duration", "40", "--seed", "2"]) == 0
    text = metadata(drive)["config"]["text"]
    config = tmp_path / "wmm.toml"
    config.write_text(re.sub(r"declination_deg = .*", 'declination_deg = "wmm"', text))
    results = []
    for extra in ([], ["--config", str(config)]):
        capsys.readouterr()
        args = ["evaluate", str(drive), "--models", "full", "--intervals", "1", "--json"]
        assert main([*args, "--workers", "1", "--quiet", *extra]) == 0
        results.append(json.loads(capsys.readouterr().out)["results"][0]["rms_h_m"])
    # the recorded declination is WMM's rounded to 1e-6 deg: the same filter, nearly
    assert results[0] is not None and results[1] == pytest.approx(results[0], rel=1e-4)


def test_a_drive_the_magnetic_model_refuses_is_noted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A drive from outside the WMM's life span under `declination_deg = "wmm"`: the compass
    goes unused, and the table says so instead of leaving the user to wonder."""
    drive = tmp_path / "drive.mcap"
    assert main(["simulate", "-o", str(drive), "--duration", "40", "--seed", "2"]) == 0
    text = metadata(drive)["config"]["text"]
    config = tmp_path / "wmm.toml"
    config.write_text(re.sub(r"declination_deg = .*", 'declination_deg = "wmm"', text))

    def refusing(lat_deg: float, lon_deg: float, alt_m: float, utc_ns: int) -> float:
        raise MagneticModelError("2031-01-01 is outside the WMM-2025 life span 2025-2030")

    monkeypatch.setattr(navigator, "declination_deg_at", refusing)  # the workers are forked
    capsys.readouterr()
    args = ["evaluate", str(drive), "--models", "full", "--intervals", "1", "--config"]
    assert main([*args, str(config), "--workers", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    notes = [line for line in out.splitlines() if line.startswith("note:")]
    assert len(notes) == 1 and "drive" in notes[0] and "life span" in notes[0]
    assert "declination_deg" in notes[0]
    assert main([*args, str(config), "--workers", "1", "--quiet", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["notes"] == notes  # for scripts too


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--duration", "0", "--duration must be > 0"),  # 0 was "unset": a 600 s drive
        ("--duration", "-5", "--duration must be > 0"),
        ("--duration", "inf", "--duration must be finite"),  # ran until killed
        ("--imu-baud", "0", "--imu-baud must be > 0"),  # ZeroDivisionError
        ("--drift-ppm", "nan", "--drift-ppm must be finite"),  # a ValueError traceback
    ],
)
def test_simulate_refuses_option_values_it_cannot_use(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str, value: str, message: str
) -> None:
    assert main(["simulate", "-o", str(tmp_path / "x.mcap"), option, value]) == 2
    assert message in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_ctrl_c_stops_every_run_of_a_simulation_at_once(tmp_path: Path) -> None:
    # the process pool finished its queued runs first (half a minute), then reported none
    import os
    import signal
    import subprocess
    import sys
    import time

    import psutil

    command = ["-m", "memsnav", "simulate", "-o", str(tmp_path / "s.mcap"),
               "--runs", "3", "--duration", "3000", "--jobs", "2"]  # fmt: skip
    # SIGINT back to its default first (a shell's background jobs ignore it; exec keeps
    # a default disposition), in a process group of its own, as a terminal's job
    with_ctrl_c = (
        "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
        f"os.execv(sys.executable, [sys.executable, *{command!r}])"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", with_ctrl_c], stderr=subprocess.PIPE, text=True, process_group=0
    )

    # Ctrl-C once the runs are going: the cluster's two worker processes are up (the
    # imports alone take seconds on a loaded machine; the command ignores Ctrl-C while
    # they start) and a moment into their runs
    def started_workers() -> bool:
        status = Path(f"/proc/{proc.pid}/status").read_text()
        ignored = int(status.split("SigIgn:")[1].split()[0], 16)
        children = psutil.Process(proc.pid).children(recursive=True)
        return len(children) >= 2 and not ignored & (1 << (signal.SIGINT - 1))

    deadline = time.monotonic() + 120
    while not started_workers():
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.2)
    time.sleep(2.0)
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole group
    started = time.monotonic()
    _, err = proc.communicate(timeout=30)
    # the cluster's close gives each busy worker its nanny's few seconds to stop, then
    # kills it; a 3000 s drive runs for minutes, the old pool's queue for half a minute
    assert proc.returncode == 130 and time.monotonic() - started < 15.0
    assert not list(tmp_path.iterdir())  # no run written, no .partial left
    assert "Traceback" not in err and "ForkPoolWorker" not in err
