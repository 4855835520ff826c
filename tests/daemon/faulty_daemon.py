"""``memsnav run`` with failing navigators: the daemon of the fault-injection test.

    python -m tests.daemon.faulty_daemon CONFIG SUMMARY AFTER FAULT [FAULT ...]

As ``memsnav run --config CONFIG --summary SUMMARY``, with the filter stage's navigators
from :class:`tests.support.faulty.FaultyNavigators` (``FAULT``: raise | nan).
"""

from __future__ import annotations

import asyncio
import json
import sys
from typing import cast

from daemon.config import load_config
from daemon.logs import LogSetup
from daemon.pipeline import load_sensor_model
from daemon.runtime import Daemon
from tests.support.faulty import Fault, FaultyNavigators


def main(argv: list[str]) -> int:
    config_path, summary_path, after, *faults = argv
    config = load_config(config_path)
    model = load_sensor_model(config.daemon.sensor_model)
    factory = FaultyNavigators(
        config.filter, model, tuple(cast(Fault, f) for f in faults), after=int(after)
    )
    logs = LogSetup(config.daemon.log_level, config.daemon.log_file)
    try:
        summary = asyncio.run(Daemon(config, logs=logs, navigator_factory=factory).run())
    finally:
        logs.close()
    with open(summary_path, "w") as f:
        json.dump(summary, f, indent=2, default=str)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
