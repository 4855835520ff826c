"""The command line's contract, over every subcommand that reads or writes files.

README "Exit codes": a refused output or an unusable input is one line on stderr,
``memsnav NAME: ...`` naming the file, exit 2, and nothing written; a device node, a
symbolic link, a directory or an input is never replaced.  The commands run in this
process through ``memsnav.cli.main`` (a traceback would fail the test, a warning too:
``filterwarnings("error")``), and once as real processes for the exit status and
stderr a user sees; the read-only place is a read-only tmpfs in a mount namespace of
its own (root passes any mode bits, a read-only mount stops even root).
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from memsnav.cli import main
from tests.memsnav.contract_cases import (
    EMPTY_IS_A_RECORDING,
    FOLDER_OUTPUTS,
    INPUT_COMMANDS,
    INPUT_KINDS,
    OUTPUT_COMMANDS,
    Files,
    make_files,
)

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.filterwarnings("error")


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Files:
    return make_files(tmp_path_factory.mktemp("inputs"))


def _one_line(err: str, command: str, name: str | None = None) -> None:
    assert "Traceback" not in err, err
    # decode's JSON summary on stderr is its documented output (as gpsdecode's), for scripts
    lines = [line for line in err.strip().splitlines() if not line.startswith("{")]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"memsnav {command.split(maxsplit=1)[0]}: "), err
    if name is not None:
        assert name in lines[0], err


# -- outputs ----------------------------------------------------------------------------


def _device(tmp: Path, files: Files) -> Path:
    return Path("/dev/full")


def _symlink(tmp: Path, files: Files) -> Path:
    target = tmp / "target.txt"
    target.write_text("kept\n")
    link = tmp / "link.out"
    link.symlink_to(target)
    return link


def _directory(tmp: Path, files: Files) -> Path:
    folder = tmp / "folder.out"
    folder.mkdir()
    return folder


def _missing_dir(tmp: Path, files: Files) -> Path:
    return tmp / "no-such-dir" / "x.out"


def _an_input(tmp: Path, files: Files) -> Path:
    return Path("{IN}")  # replaced by the command's own input below


OUTPUTS: dict[str, Callable[[Path, Files], Path]] = {
    "device": _device,
    "symlink": _symlink,
    "directory": _directory,
    "missing-dir": _missing_dir,
    "input": _an_input,
}


def _snapshot(path: Path) -> tuple[int, bytes | None, str | None]:
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        return st.st_mode, Path(path).read_bytes(), os.readlink(path)
    if stat.S_ISREG(st.st_mode):
        return st.st_mode, Path(path).read_bytes(), None
    if stat.S_ISDIR(st.st_mode):
        return st.st_mode, None, ",".join(sorted(os.listdir(path)))
    return st.st_mode, None, str(st.st_rdev)


def _applies(command: str, case: str) -> bool:
    """A folder output may be an existing folder; a command without input has no input
    to write over."""
    if case == "directory":
        return command not in FOLDER_OUTPUTS
    return case != "input" or OUTPUT_COMMANDS[command][1] is not None


@pytest.mark.parametrize(
    ("command", "case"),
    [(c, k) for c in OUTPUT_COMMANDS for k in OUTPUTS if _applies(c, k)],
)
def test_an_output_that_would_destroy_something_is_refused_in_one_line(
    command: str, case: str, files: Files, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    template, input_name = OUTPUT_COMMANDS[command]
    given = files[input_name] if input_name else None
    if case == "input":
        assert given is not None
        mine = tmp_path / given.name  # a copy: the shared inputs stay as made
        shutil.copy(given, mine)
        given = output = mine
    else:
        output = OUTPUTS[case](tmp_path, files)
    before = _snapshot(output) if os.path.lexists(output) else None
    argv = [part.format(IN=given, OUT=output, **files.paths()) for part in template.split()]
    code = main(argv)
    _one_line(capsys.readouterr().err, command, str(output))
    assert code == 2
    if before is None:
        assert not os.path.lexists(output) and not output.parent.exists()
    else:
        assert _snapshot(output) == before  # the node, the link and its target unchanged
    assert not list(tmp_path.glob("*.partial"))


def test_export_onto_dev_full_as_a_process_leaves_the_device(files: Files) -> None:
    # the issue's own command: it used to turn /dev/full into a 44 KB GPX file
    proc = subprocess.run(
        [sys.executable, "-m", "memsnav", "export", str(files["mcap"]), "--format", "gpx",
         "-o", "/dev/full"],
        capture_output=True, text=True, timeout=120, cwd=REPO, check=False,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    _one_line(proc.stderr, "export", "/dev/full")
    assert stat.S_ISCHR(os.lstat("/dev/full").st_mode)


def test_as_a_process_read_only_places_and_bad_inputs_are_one_line(
    files: Files, tmp_path: Path
) -> None:
    """The read-only place, and every bad input again, in one real process (no pytest
    capturing its warnings or log lines)."""
    place = tmp_path / "ro"
    place.mkdir()
    child = [sys.executable, "-m", "tests.memsnav.contract_cases", str(place), str(files.root)]
    if os.geteuid() == 0:  # root writes through mode bits: a read-only mount it is
        script = f"mount -t tmpfs -o ro tmpfs {place} && exec {' '.join(child)}"
        args = ["unshare", "--mount", "--propagation", "private", "sh", "-c", script]
    else:
        place.chmod(0o555)  # access(2) is honest for a user
        args = child
    proc = subprocess.run(
        args, capture_output=True, text=True, timeout=120, cwd=REPO, check=False
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    results = [json.loads(line) for line in proc.stdout.splitlines()]
    read_only = [r for r in results if r["case"] == "read-only"]
    assert {r["command"] for r in read_only} == set(OUTPUT_COMMANDS)
    for r in read_only:
        assert r["code"] == 2, r
        _one_line(r["err"], r["command"], "not writable")
        assert r["left"] == [], r
    inputs = [r for r in results if r["case"] != "read-only"]
    expected = len(INPUT_COMMANDS) * len(INPUT_KINDS) - len(EMPTY_IS_A_RECORDING)
    assert len(inputs) == expected
    for r in inputs:
        assert r["code"] == 2, r
        _one_line(r["err"], r["command"], r["file"])


# -- inputs -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("command", "kind"),
    [
        (c, k)
        for c in INPUT_COMMANDS
        for k in INPUT_KINDS
        if not (k == "empty" and c in EMPTY_IS_A_RECORDING)
    ],
)
def test_an_unusable_input_is_one_line_naming_it(
    command: str, kind: str, files: Files, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = files[kind]
    others = files.paths()
    argv = [
        part.format(IN=bad, OUT=tmp_path / "out.x", **others)
        for part in INPUT_COMMANDS[command].split()
    ]
    code = main(argv)
    _one_line(capsys.readouterr().err, command, str(bad))
    assert code == 2
    assert not list(tmp_path.iterdir())  # nothing written


def test_info_lists_an_empty_file_as_a_recording_cut_short(
    files: Files, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["info", str(files["empty"])]) == 0
    assert "NOT finished" in capsys.readouterr().out


def test_no_records_in_a_capture_is_exit_2_with_a_hint(
    files: Files, capsys: pytest.CaptureFixture[str]
) -> None:
    # NMEA text decoded as SiRF binary: it exited 0 with 0 frames and no hint
    assert main(["decode", "--protocol", "sirf", str(files["nmea"])]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert json.loads(err[0])["records"] == {}  # the summary still comes, for scripts
    assert err[1].startswith("memsnav decode: ") and "try --protocol nmea" in err[1]


def test_export_of_an_unknown_topic_names_the_known_ones(
    files: Files, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["export", str(files["mcap"]), "--topic", "/nonexistent"]) == 2
    err = capsys.readouterr().err
    _one_line(err, "export", "/nonexistent")
    assert "/gps/fix" in err and "/truth" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["demo", "--duration", "inf"],
        ["demo", "--duration", "nan"],
        ["demo", "--duration", "-5"],
        ["demo", "--duration", "10"],
        ["evaluate", "{mcap}", "--workers", "-3"],
        ["simulate", "-o", "{tmp}/x.mcap", "--imu-rate", "inf"],
    ],
)
def test_out_of_range_options_are_refused_before_any_work(
    argv: list[str], files: Files, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [a.format(mcap=files["mcap"], tmp=tmp_path) for a in argv]
    assert main(args) == 2
    _one_line(capsys.readouterr().err, argv[0])
    assert not list(tmp_path.iterdir())
