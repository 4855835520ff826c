"""Benchmarks: ``python -m bench [NAME ...]`` (or ``./dev bench``).

Each ``bench/bench_<name>.py`` defines ``main(argv: list[str]) -> int`` and
writes its results with :func:`bench.report.write_section`.
"""
