"""``memsnav decode``: JSON lines on stdout, a JSON summary on stderr, gpsd headers skipped."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from drivers import registry
from memsnav import cli
from memsnav.cmd_decode import parse_option
from tests.support.shared import REPO, gpsd_corpus

GP320 = "gp-320fw-2019-04-07-coldboot.log"


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, list[dict], dict]:  # type: ignore[type-arg]
    code = cli.main(["decode", *argv])
    captured = capsys.readouterr()
    lines = [json.loads(line) for line in captured.out.splitlines()]
    summary = json.loads(captured.err.strip().splitlines()[-1]) if captured.err.strip() else {}
    return code, lines, summary


def test_nmea_capture(capsys: pytest.CaptureFixture[str]) -> None:
    code, lines, summary = run(["--protocol", "nmea", str(gpsd_corpus() / GP320)], capsys)
    assert code == 0
    fixes = [line for line in lines if line["class"] == "GpsFix"]
    assert len(fixes) == 20
    good = next(f for f in fixes if f["time_utc"] == "2019-04-07T00:03:45.030Z")
    assert good["fix_mode"] == 3 and abs(good["lat_deg"] - 48.149988333) < 1e-6
    assert abs(good["lon_deg"] - 11.584663333) < 1e-6 and abs(good["speed_mps"] - 0.051) < 5e-4
    assert good["track_deg"] == 0.0
    assert summary["frames"] == 91 and summary["rejected"] == 46
    assert summary["rejected_by_reason"]["bad-checksum"] > 0
    assert summary["bytes_dropped_by_reason"]["junk"] > 0
    assert summary["header_bytes"] > 0  # the '#' lines were not decoded
    assert summary["records"]["GpsFix"] == 20


def test_sirf_capture_uses_the_header_date_for_the_week(capsys: pytest.CaptureFixture[str]) -> None:
    path = str(gpsd_corpus() / "bu303b-nofix.log")
    code, lines, summary = run(["--protocol", "sirf", path, "--option", "leap_seconds=18"], capsys)
    assert code == 0
    times = [line["time_utc"] for line in lines if line["class"] == "GpsFix"]
    assert times[0] == "2002-11-10T00:05:59.970Z"  # what gpsd prints
    assert summary["options"] == {"leap_seconds": 18, "reference_date": "2005-06-08"}
    assert summary["frames"] == 43 and summary["rejected"] == 0
    assert summary["decoder"]["ignored:27"] == 6


def test_gps_auto_framing_and_stdin() -> None:
    path = gpsd_corpus() / "holux-gm-210.log"
    done = subprocess.run(
        [sys.executable, "-m", "memsnav", "decode", "--protocol", "gps", "-"],
        input=path.read_bytes(),
        capture_output=True,
        cwd=REPO,
        check=True,
    )
    lines = [json.loads(line) for line in done.stdout.splitlines()]
    summary = json.loads(done.stderr.splitlines()[-1])
    assert summary["rejected_by_reason"] == {"no-checksum": 1}
    assert {line["class"] for line in lines} == {"GpsFix", "SatelliteView"}
    assert all(line["fix_mode"] == 1 for line in lines if line["class"] == "GpsFix")


def test_bad_option_and_missing_file_exit_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert cli.main(["decode", "--protocol", "nmea", str(tmp_path / "none.log")]) == 2
    f = tmp_path / "x.log"
    f.write_bytes(b"$GPGGA\r\n")
    assert cli.main(["decode", "--protocol", "sirf", str(f), "--option", "no_such=1"]) == 2
    assert "sirf.no_such" in capsys.readouterr().err


def test_every_registered_protocol_is_offered() -> None:
    parser = __import__("argparse").ArgumentParser()
    from memsnav import cmd_decode

    cmd_decode.add_arguments(parser)
    action = next(a for a in parser._actions if a.dest == "protocol")
    assert list(action.choices or []) == list(registry.PROTOCOLS)
    assert {"nmea", "sirf", "gps", "rga300ca", "hmr3300"} <= set(registry.PROTOCOLS)


def test_option_values_are_toml() -> None:
    assert parse_option("leap_seconds=18") == ("leap_seconds", 18)
    assert parse_option('reference_date="2005-06-08"') == ("reference_date", "2005-06-08")
    assert parse_option("fix_from=mid41") == ("fix_from", "mid41")
    assert parse_option("fix_sentences=['GGA','RMC']") == ("fix_sentences", ["GGA", "RMC"])
