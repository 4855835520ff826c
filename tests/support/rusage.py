"""Run a program and write its exit code, CPU time and peak RSS (from wait4) to a file.

``python -m tests.support.rusage OUT.json PROGRAM ARGS...``; a SIGTERM is passed on to
the program.  The program is forked from this small process on purpose: a child forked
straight from a large test process starts with that process's resident pages, and Linux
keeps that high-water mark across exec, so a pytest worker grown to 400 MB would see
every child it starts at 400 MB.
"""

from __future__ import annotations

import json
import os
import signal
import sys


def main() -> None:
    out, argv = sys.argv[1], sys.argv[2:]
    pid = os.fork()
    if pid == 0:
        os.execvp(argv[0], argv)
    signal.signal(signal.SIGTERM, lambda *_: os.kill(pid, signal.SIGTERM))
    _, status, usage = os.wait4(pid, 0)
    with open(out, "w") as f:
        json.dump(
            {
                "returncode": os.waitstatus_to_exitcode(status),
                "cpu_s": usage.ru_utime + usage.ru_stime,
                "max_rss_mb": usage.ru_maxrss / 1024,
            },
            f,
        )


if __name__ == "__main__":
    main()
