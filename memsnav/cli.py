"""``memsnav SUBCOMMAND ...``: dispatch to the rooms.

Each subcommand lives in its own module ``memsnav/cmd_<name>.py`` that
defines ``add_arguments(parser)`` and ``run(args) -> int``.  Modules are
imported only when their subcommand runs, so ``memsnav decode`` does not pay
for numpy or matplotlib.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from memsnav import __version__
from memsnav.errors import BAD_INPUT, DONE, FAILED, INTERRUPTED, report
from recorder.partial import OutputPathError

# name -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "run": ("memsnav.cmd_run", "run the vehicle daemon (what systemd starts)"),
    "demo": ("memsnav.cmd_demo", "simulated vehicle on virtual serial ports, end to end"),
    "decode": ("memsnav.cmd_decode", "decode a raw device capture to JSON lines"),
    "simulate": ("memsnav.cmd_simulate", "simulate drives to MCAP"),
    "replay": ("memsnav.cmd_replay", "re-run a recording through the pipeline"),
    "evaluate": ("memsnav.cmd_evaluate", "Table 4: RMS error per GPS update interval and model"),
    "import": ("memsnav.cmd_import", "import a public dataset (CSV, RTKLIB .pos) to MCAP"),
    "calibrate": ("memsnav.cmd_calibrate", "accelerometer / gyro lab calibration"),
    "model": ("memsnav.cmd_model", "stochastic model of a static record (AR, GM, Allan)"),
    "experiment": ("memsnav.cmd_experiment", "the paper's procedure end to end: fits, Table 4"),
    "info": ("memsnav.cmd_info", "channels, counts, time range and gaps of a recording"),
    "recover": ("memsnav.cmd_recover", "rebuild a truncated recording"),
    "export": ("memsnav.cmd_export", "export positions and poses as CSV, GeoJSON or GPX"),
    "check-config": ("memsnav.cmd_check_config", "validate a configuration file"),
    "monitor": ("memsnav.cmd_monitor", "vehicles live from MQTT: clock, devices, recorder, pose"),
}


def _top_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="memsnav",
        description="Logging and fusion of low-cost vehicle navigation sensors.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="subcommands:\n"
        + "\n".join(f"  {name:<13} {text}" for name, (_, text) in SUBCOMMANDS.items())
        + "\n\n'memsnav SUBCOMMAND --help' for the options of one.",
    )
    parser.add_argument("--version", action="version", version=f"memsnav {__version__}")
    parser.add_argument("subcommand", choices=list(SUBCOMMANDS), metavar="SUBCOMMAND")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] not in SUBCOMMANDS:
        _top_parser().parse_args(args[:1])  # prints help / version / the error, exits
        return 2
    name = args[0]
    module_name, help_text = SUBCOMMANDS[name]
    try:  # Ctrl-C while numpy and the rest still load is an interrupt too, not a traceback
        module = importlib.import_module(module_name)
        parser = argparse.ArgumentParser(prog=f"memsnav {name}", description=help_text)
        module.add_arguments(parser)
        ns = parser.parse_args(args[1:])  # bad usage: argparse's one line, exit 2
        return int(module.run(ns))
    except KeyboardInterrupt:
        return INTERRUPTED
    except BrokenPipeError:
        return DONE
    except OutputPathError as exc:  # a refused output found deep in a command
        return report(name, exc, BAD_INPUT)
    except OSError as exc:  # a disk full or a device gone midway: one line, not a traceback
        where = f"{exc.filename}: " if exc.filename else ""
        return report(name, f"{where}{exc.strerror or exc}", FAILED)


if __name__ == "__main__":
    sys.exit(main())
