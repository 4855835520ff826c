"""What the commands print and write: decode's -o, compass --output, info's layout,
a summary line by default and the JSON with --json."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from memsnav.cli import main
from tests.memsnav.contract_cases import Files, make_files


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Files:
    return make_files(tmp_path_factory.mktemp("inputs"))


def test_decode_o_is_the_output_and_option_the_protocol_options(
    files: Files, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "records.jsonl"
    argv = ["decode", "--protocol", "nmea", str(files["nmea"]), "-o", str(out)]
    assert main([*argv, "--option", 'reference_date="2019-04-07"']) == 0
    captured = capsys.readouterr()
    assert captured.out == ""  # the records went to the file
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert records and {r["class"] for r in records} == {"GpsFix"}
    assert json.loads(captured.err)["options"]["reference_date"] == "2019-04-07"


def test_compass_output_holds_what_json_prints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    turn = tmp_path / "turn.csv"
    points = [(120 + 300 * math.cos(a), -40 + 260 * math.sin(a)) for a in _angles(72)]
    turn.write_text("x,y\n" + "".join(f"{x:.3f},{y:.3f}\n" for x, y in points))
    out = tmp_path / "compass.json"
    args = ["calibrate", "compass", str(turn), "--declination", "17.183"]
    assert main([*args, "--json", "--output", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads(out.read_text())
    assert written == printed
    assert written["turns"][0]["hard_iron"] == pytest.approx([120, -40], abs=0.01)
    assert written["declination"]["degrees_east"] == 17.183


def _angles(n: int) -> list[float]:
    return [2 * math.pi * k / n for k in range(n)]


def test_info_keeps_its_layout_with_a_recorded_config(
    files: Files, capsys: pytest.CaptureFixture[str]
) -> None:
    # the recorded config's 30 lines used to break into the header, one per line
    assert main(["info", str(files["mcap"])]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = lines[: lines.index("")]
    labels = ("file:", "size:", "library:", "time range:", "messages:", "metadata:")
    assert all(line.startswith(labels) for line in header), header
    assert any("config: text=<" in line and "lines" in line for line in header)


def test_a_summary_line_by_default_and_the_counts_with_json(
    files: Files, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "replayed.mcap"
    assert main(["replay", str(files["mcap"]), "-o", str(out)]) == 0
    summary = capsys.readouterr().out.strip().splitlines()
    assert len(summary) == 1 and summary[0].startswith(f"{out}: ") and "poses" in summary[0]
    assert main(["replay", str(files["mcap"]), "-o", str(out), "--json"]) == 0
    counts = json.loads(capsys.readouterr().out)
    assert counts["output"] == str(out) and counts["poses"] > 0  # the keys scripts read
