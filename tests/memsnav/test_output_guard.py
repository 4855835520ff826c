"""recorder.partial's output guard where the command line cannot time it: a path that
changes while a tool runs, a planted ``.partial`` link, a named pipe (no hang)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from recorder.partial import OutputPathError, check_output_path, written_when_finished


def test_a_link_put_at_the_output_while_the_tool_ran_is_not_replaced(tmp_path: Path) -> None:
    out = tmp_path / "drive.mcap"
    precious = tmp_path / "precious"
    precious.write_bytes(b"keep me")
    refused = pytest.raises(OutputPathError, match="symbolic link")
    with refused, written_when_finished(out) as partial:
        partial.file.write(b"new")
        out.symlink_to(precious)  # after the check, before the rename
    assert out.is_symlink() and precious.read_bytes() == b"keep me"
    assert not (tmp_path / "drive.mcap.partial").exists()


def test_a_planted_partial_link_is_never_written_through(tmp_path: Path) -> None:
    out = tmp_path / "drive.mcap"
    precious = tmp_path / "precious"
    precious.write_bytes(b"keep me")
    (tmp_path / "drive.mcap.partial").symlink_to(precious)
    with pytest.raises(OutputPathError, match="symbolic link"), written_when_finished(out):
        pass
    assert precious.read_bytes() == b"keep me" and not out.exists()


def test_a_named_pipe_is_refused_without_opening_it(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(OutputPathError, match="named pipe"):
        check_output_path(fifo)  # opening it for writing would block with no reader


def test_a_hard_link_to_an_input_is_that_input(tmp_path: Path) -> None:
    given = tmp_path / "in.csv"
    given.write_text("a\n1\n")
    other = tmp_path / "other-name.csv"
    os.link(given, other)
    with pytest.raises(OutputPathError, match="is an input"):
        check_output_path(other, [given])
    assert check_output_path(tmp_path / "new.csv", [given]) == tmp_path / "new.csv"
