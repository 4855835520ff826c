"""Run benchmarks by name: ``python -m bench`` lists them, ``python -m bench NAME [ARGS]``."""

from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path


def _names() -> list[str]:
    here = str(Path(__file__).parent)
    return sorted(
        m.name.removeprefix("bench_")
        for m in pkgutil.iter_modules([here])
        if m.name.startswith("bench_")
    )


def main(argv: list[str]) -> int:
    names = _names()
    if not argv or argv[0] in ("-h", "--help"):
        print("benchmarks:", ", ".join(names) or "(none)")
        print("usage: python -m bench NAME [ARGS]   |   python -m bench all")
        return 0
    if argv[0] == "all":
        return max((importlib.import_module(f"bench.bench_{n}").main([]) for n in names), default=0)
    if argv[0] not in names:
        print(f"unknown benchmark {argv[0]!r}; known: {', '.join(names)}", file=sys.stderr)
        return 2
    return int(importlib.import_module(f"bench.bench_{argv[0]}").main(argv[1:]))


sys.exit(main(sys.argv[1:]))
