"""The commands and files of the CLI contract test (tests/memsnav/test_cli_contract.py).

Run as a module (``python -m tests.memsnav.contract_cases PLACE ROOT``) it is the
read-only child: every output command aimed into PLACE, one JSON line per command.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

# name -> (argv template, which input file {IN} is); {OUT} is the output path under test
OUTPUT_COMMANDS: dict[str, tuple[str, str | None]] = {
    "export": ("export {IN} --format gpx -o {OUT}", "mcap"),
    "recover": ("recover {IN} -o {OUT}", "mcap"),
    "replay": ("replay {IN} -o {OUT}", "mcap"),
    "simulate": ("simulate -o {OUT} --duration 5", None),
    "import": ("import --imu-csv {IN} --gnss-csv {gnss} -o {OUT}", "imu"),
    "decode": ("decode --protocol nmea {IN} -o {OUT}", "nmea"),
    "model": ("model {IN} --rate 20 --quiet --sensor-model {OUT}", "series"),
    "model --report": ("model {IN} --rate 20 --quiet --report {OUT}", "series"),
    "calibrate accel": ("calibrate accel static {IN} --output {OUT}", "static"),
    "calibrate gyro": ("calibrate gyro {IN} --rate 20 --output {OUT}", "series"),
    "calibrate compass": ("calibrate compass {IN} --declination 1 --output {OUT}", "turn"),
    "evaluate --report": ("evaluate {IN} --report {OUT}", "mcap"),
    "demo": ("demo --no-mqtt -o {OUT}", None),
}

FOLDER_OUTPUTS = ("model --report", "evaluate --report", "demo")  # {OUT} is a folder

# name -> argv template with {IN} the unusable input
INPUT_COMMANDS: dict[str, str] = {
    "export": "export {IN}",
    "recover": "recover {IN} -o {OUT}",
    "replay": "replay {IN} -o {OUT}",
    "info": "info {IN}",
    "evaluate": "evaluate {IN}",
    "decode": "decode --protocol nmea {IN}",
    "import imu": "import --imu-csv {IN} --gnss-csv {gnss} -o {OUT}",
    "import gnss": "import --imu-csv {imu} --rtklib-pos {IN} -o {OUT}",
    "model": "model {IN} --rate 20 --quiet",
    "calibrate accel": "calibrate accel static {IN}",
    "calibrate gyro": "calibrate gyro {IN} --rate 20",
    "calibrate compass": "calibrate compass {IN} --declination 1",
    "replay --config": "replay {mcap} --config {IN} -o {OUT}",
}


INPUT_KINDS = ("garbage", "empty", "binary", "directory")
# info lists an empty file as a recording cut before its magic (docs/recording.md): what
# the recorder leaves when killed at once, so not an error there
EMPTY_IS_A_RECORDING = ("info",)


@dataclass(frozen=True)
class Files:
    root: Path

    def __getitem__(self, name: str) -> Path:
        return self.paths()[name]

    def paths(self) -> dict[str, Path]:
        return {p.stem: p for p in self.root.iterdir()}


def make_files(root: Path) -> Files:
    """Small real inputs (a simulated recording, CSVs, a capture) and bad ones."""
    from memsnav.cli import main

    with contextlib.redirect_stdout(io.StringIO()):
        code = main(["simulate", "-o", str(root / "mcap.mcap"), "--duration", "5"])
    assert code == 0
    header = "gps_week,gps_sow_s,acc_x_mps2,acc_y_mps2,acc_z_mps2,"
    header += "gyro_x_radps,gyro_y_radps,gyro_z_radps,imu_counter_ms\n"
    rows = "".join(f"2000,{1 + k / 100:.2f},0,0,9.8,0,0,0,{10 * k}\n" for k in range(5))
    (root / "imu.csv").write_text(header + rows)
    (root / "gnss.csv").write_text("gps_week,gps_sow_s,lat\n2000,1.0,51.0\n")
    (root / "series.csv").write_text("gyro_z\n" + "0.001\n" * 300)
    (root / "static.csv").write_text("accel_x,ref_x\n9.8,1\n-9.8,-1\n")
    (root / "turn.csv").write_text("x,y\n1,0\n0,1\n-1,0\n0,-1\n")
    body = "GPGGA,000345.03,4808.9993,N,01137.6033,E,1,06,1.5,520.2,M,47.0,M,,"
    checksum = 0
    for char in body.encode():
        checksum ^= char
    (root / "nmea.log").write_text(f"${body}*{checksum:02X}\r\n" * 3)
    (root / "garbage.txt").write_text("not,a,recording\nhello,world\n")
    (root / "empty.csv").write_bytes(b"")
    (root / "binary.bin").write_bytes(b"\x7fELF\x02\x01\x01\x00" + bytes(range(256)) * 8)
    (root / "directory").mkdir()
    return Files(root)


def _run(argv: list[str]) -> tuple[int, str]:
    """``main(argv)``: its exit code and all it wrote to stderr (warnings and log lines
    of a real process included: nothing here captures them as pytest would)."""
    from memsnav.cli import main

    err = io.StringIO()
    out = io.TextIOWrapper(io.BytesIO())  # with a .buffer, as a process's stdout has
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main(argv)
    return code, err.getvalue()


def _child(place: Path, root: Path) -> None:
    """Every output command into the read-only PLACE, then every unusable input: one JSON
    line per run, as a real process (no pytest) sees them."""
    files = Files(root)
    for name, (template, input_name) in OUTPUT_COMMANDS.items():
        given = files[input_name] if input_name else None
        argv = [p.format(IN=given, OUT=place / "out.x", **files.paths()) for p in template.split()]
        code, err = _run(argv)
        left = sorted(os.listdir(place))
        print(json.dumps({"case": "read-only", "command": name, "code": code, "err": err,
                          "left": left}))  # fmt: skip
    for name, template in INPUT_COMMANDS.items():
        for kind in INPUT_KINDS:
            if kind == "empty" and name in EMPTY_IS_A_RECORDING:
                continue
            bad = files[kind]
            with tempfile.TemporaryDirectory() as writable:  # outside the read-only place
                out = Path(writable) / "out.x"
                argv = [p.format(IN=bad, OUT=out, **files.paths()) for p in template.split()]
                code, err = _run(argv)
            print(json.dumps({"case": kind, "command": name, "code": code, "err": err,
                              "file": str(bad)}))  # fmt: skip


if __name__ == "__main__":
    _child(Path(sys.argv[1]), Path(sys.argv[2]))
