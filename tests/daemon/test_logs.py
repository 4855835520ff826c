"""The daemon's log file: reopened on SIGHUP, and a file that cannot be opened never
raises into the daemon (it raised in Daemon.rotate and skipped the recording's rotation)."""

from __future__ import annotations

import asyncio
import logging
import os
import shutil
import signal
from pathlib import Path

import pytest

from daemon.config import parse_config
from daemon.logs import LogSetup
from daemon.runtime import Daemon


class Clock:
    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def test_a_log_directory_removed_before_sighup_is_said_counted_and_comes_back(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    directory = tmp_path / "log"
    directory.mkdir()
    path = directory / "memsnav.log"
    logs = LogSetup("info", str(path))
    assert logs._file is not None
    clock = Clock()
    logs._file._monotonic = clock  # the retry waits on a clock of the test's
    log = logging.getLogger("memsnav.test")
    try:
        log.info("before")
        shutil.rmtree(directory)  # logrotate gone wrong, or an operator
        logs.reopen()  # SIGHUP: must not raise
        log.info("while the directory is missing")
        log.info("still missing")
        assert logs.failed_opens == 1 and logs.lost_records == 2
        err = capsys.readouterr().err
        assert err.count("cannot be opened (No such file or directory)") == 1  # one line
        directory.mkdir()
        log.info("too early: the retry waits RETRY_S")
        assert not path.exists() and logs.lost_records == 3
        clock.now_s += 5.0
        log.info("after")  # the retry opens the file again, by itself
        assert path.read_text().splitlines()[-1].endswith("memsnav.test: after")
        assert "open again (3 records lost)" in capsys.readouterr().err
    finally:
        logs.close()


def test_sighup_with_the_log_directory_gone_still_rotates_the_recording(
    tmp_path: Path,
) -> None:
    (tmp_path / "log").mkdir()
    config = parse_config(
        f"""
[daemon]
run_filter = false
log_file = "{tmp_path / "log" / "memsnav.log"}"
[mqtt]
enabled = false
[recorder]
directory = "{tmp_path / "rec"}"
fsync = false
"""
    )
    logs = LogSetup("info", config.daemon.log_file)
    daemon = Daemon(config, logs=logs)

    async def main() -> None:
        task = asyncio.create_task(daemon.run())
        await asyncio.sleep(0.5)
        shutil.rmtree(tmp_path / "log")
        os.kill(os.getpid(), signal.SIGHUP)
        await asyncio.sleep(0.5)
        os.kill(os.getpid(), signal.SIGTERM)
        await asyncio.wait_for(task, 10.0)

    try:
        asyncio.run(main())
    finally:
        logs.close()
    assert daemon.event_counts["sighup"] == 1
    assert logs.failed_opens >= 1
    assert len(list((tmp_path / "rec").glob("*.mcap"))) == 2  # rotated all the same
