"""Soak: the real daemon under a seeded fault schedule; writes the soak section of RELIABILITY.md.

``python -m bench soak [--duration-s 3600] [--speed 10] [--seed 1] [--out DIR]``

Default: one hour of simulated driving at ten times real pace (6 minutes of
wall time) through the pseudo-terminal path; see :mod:`bench.soak.harness`
for the pieces and :mod:`bench.soak.analysis` for what is judged.  Exit
status 1 when a "Must show" item fails.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import json
import pickle
import tempfile
from pathlib import Path

from bench.report import write_section
from bench.soak.analysis import judge
from bench.soak.harness import environment_note, run_soak
from bench.soak.report import markdown

RELIABILITY_MD = Path(__file__).resolve().parent.parent / "RELIABILITY.md"


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench soak", description=__doc__)
    parser.add_argument("--duration-s", type=float, default=3600.0, help="simulated seconds")
    parser.add_argument("--speed", type=float, default=10.0, help="times real pace")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, help="run folder (default: a new temporary one)")
    parser.add_argument("--no-write", action="store_true", help="do not touch RELIABILITY.md")
    parser.add_argument(
        "--judge", type=Path, metavar="DIR", help="judge the run saved in DIR again (no new run)"
    )
    args = parser.parse_args(argv)
    if args.judge is not None:
        out = args.judge
        with (out / "run.pickle").open("rb") as f:
            run, environment = pickle.load(f)  # our own file, written below
    else:
        stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
        out = args.out or Path(tempfile.gettempdir()) / f"memsnav-soak-{stamp}"
        environment = environment_note()
        run = run_soak(args.duration_s, args.speed, args.seed, out)
        with (out / "run.pickle").open("wb") as f:  # to judge the same run again: --judge
            pickle.dump((run, environment), f)
    verdict = judge(run)
    md = markdown(run, verdict, environment)
    print(md)
    (out / "verdict.json").write_text(
        json.dumps(dataclasses.asdict(verdict), indent=1, default=str)
    )
    print(f"\nrun folder: {out}")
    if not args.no_write:
        write_section("soak", md, path=RELIABILITY_MD)
    return 0 if verdict.ok else 1
