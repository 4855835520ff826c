"""The navigation filter: FilterPy reference side by side, throughput, decimation, NEES/NIS.

``python -m bench filter [--seeds N]`` writes the ``filter`` section of BENCHMARKS.md.

1. Ours vs the paper model written plainly with FilterPy (bench/filterpy_reference.py) on
   the same simulated 100 Hz RGA300CA drive: max position difference with the same
   discretisation (``covariance_every_n = 1``), IMU samples/s of ``predict`` alone and end
   to end (``predict`` + GPS updates at 1 Hz + a Pose per sample).
2. Covariance propagation every N IMU samples: horizontal RMS against truth and the largest
   position difference to N = 1 (GPS every 10 s), over seeded drives.
3. NEES per state and NIS per measurement over 20 seeded drives per model set.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable

import numpy as np

from bench import filterpy_reference as reference
from bench.filter_consistency import STATES, horizontal_rms, run_seeds, start_navigator
from bench.report import write_section
from drivers.records import GpsFix, ImuSample
from fusion import models, stage
from fusion.config import FilterConfig
from fusion.navigator import Navigator
from replay.sim.sensors import simulate_drive
from replay.sim.trajectory import paper_drive

SM = models.load_default("rga300ca-paper")


def _track(nav: Navigator, records: list[object]) -> list[tuple[int, float, float]]:
    """(time, north, east) after every IMU sample, GPS fixes applied: as reference.run."""
    out: list[tuple[int, float, float]] = []
    for record in records:
        if isinstance(record, ImuSample):
            nav.predict(record)
            out.append((nav.time_ns or 0, nav.n, nav.e))
        elif isinstance(record, GpsFix):
            nav.update(record)
    return out


def side_by_side(lines: list[str]) -> None:
    drive = simulate_drive(paper_drive(1, duration_s=300, static_start_s=30), SM, seed=1,
                           imu_rate_hz=100.0)  # fmt: skip
    records = stage.merge(drive.imu, drive.gps, drive.compass)
    lines += [
        "### Ours vs FilterPy (paper model, simulated 100 Hz RGA300CA drive, 300 s)",
        "",
        "| model set | states | max abs position diff (m) | predict: ours N=1 / N=5 / N=10 "
        "| predict: FilterPy | ratio N=1 / N=5 / N=10 | end to end: ours N=1 / N=5 | end to end: "
        "FilterPy | ratio N=1 / N=5 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for model_set in ("paper-ar", "paper-gm"):

        def config(n: int, model_set: str = model_set) -> FilterConfig:
            return FilterConfig(model_set=model_set, init_static_s=20, covariance_every_n=n,  # type: ignore[arg-type]
                                gating=False)  # fmt: skip

        def started(n: int) -> tuple[Navigator, int]:
            nav = Navigator(config(n), SM)
            return nav, start_navigator(nav, records)

        nav1, i = started(1)
        rest = records[i:]
        imu = [r for r in rest if isinstance(r, ImuSample)]
        start = reference.Start.of(nav1)
        makers: dict[str, Callable[[], Navigator | reference.PaperFilter]] = {
            "1": lambda: started(1)[0],
            "5": lambda: started(5)[0],
            "10": lambda: started(10)[0],
            "ref": lambda m=model_set, st=start: reference.PaperFilter(SM, m, st),  # type: ignore[misc]
        }
        rates = dict.fromkeys(makers, 0.0)
        for _ in range(3):  # interleaved, best of 3: the machine is shared
            for name, make in makers.items():
                obj = make()
                t0 = time.process_time()
                for sample in imu:
                    obj.predict(sample)
                rates[name] = max(rates[name], len(imu) / (time.process_time() - t0))
        e2e = {"1": 0.0, "5": 0.0, "ref": 0.0}
        ours: list[tuple[int, float, float]] = []
        theirs: list[tuple[int, float, float]] = []
        for _ in range(3):  # interleaved, best of 3
            for name in ("1", "5"):
                nav, j = started(int(name))
                t0 = time.process_time()
                track = _track(nav, records[j:])
                e2e[name] = max(e2e[name], len(imu) / (time.process_time() - t0))
                ours = track if name == "1" else ours
            t0 = time.process_time()
            theirs = reference.run(rest, SM, model_set, start)
            e2e["ref"] = max(e2e["ref"], len(imu) / (time.process_time() - t0))
        a = np.array([(x, y) for _, x, y in ours])
        b = np.array([(x, y) for _, x, y in theirs])
        diff = float(np.max(np.abs(a - b)))
        ref_rate = rates["ref"]
        lines.append(
            f"| {model_set} | {nav1.dim} | {diff:.1e} | {rates['1']:,.0f} / {rates['5']:,.0f} / "
            f"{rates['10']:,.0f} | {ref_rate:,.0f} | {rates['1'] / ref_rate:.1f}x / "
            f"{rates['5'] / ref_rate:.1f}x / {rates['10'] / ref_rate:.1f}x | {e2e['1']:,.0f} / "
            f"{e2e['5']:,.0f} | {e2e['ref']:,.0f} | {e2e['1'] / e2e['ref']:.1f}x / "
            f"{e2e['5'] / e2e['ref']:.1f}x |"
        )
    lines += [
        "",
        "IMU samples per second (higher is better); N = covariance propagated every N IMU "
        "samples (mechanization and bias models every sample; N = 1 is the FilterPy "
        "reference's discretisation, hence the identical estimates).  Process CPU time (the "
        "machine is shared), best of 3 interleaved runs.  `predict` alone: every sample.  "
        "End to end: `predict` for every sample, GPS position updates at 1 Hz and the "
        "position read after each sample, the same loop for both.",
        "",
    ]


def decimation(lines: list[str], seeds: range) -> None:
    lines += [
        "### Covariance propagation every N samples: effect on accuracy",
        "",
        "Simulated drives (240 s) with the IMU at 100 Hz and at 20 Hz, GPS every 10 s, mean "
        f"over seeds {seeds.start}-{seeds.stop - 1}.",
        "",
        "| IMU rate | model set | N | horizontal RMS vs truth (m) | max position diff to N=1 (m) |",
        "|---|---|---|---|---|",
    ]
    for rate in (100.0, 20.0):
        drives = [
            simulate_drive(
                paper_drive(s, duration_s=240, static_start_s=30), SM, seed=s, imu_rate_hz=rate
            )
            for s in seeds
        ]
        for model_set in ("paper-ar", "full"):
            base: list[np.ndarray] = []
            for n in (1, 5, 10, 20):
                rms, diffs = [], []
                for k, drive in enumerate(drives):
                    cfg = FilterConfig(
                        model_set=model_set,
                        init_static_s=20,
                        covariance_every_n=n,
                        declination_deg=math.degrees(drive.declination_rad),
                    )
                    records = stage.merge(drive.imu, drive.gps, drive.compass)
                    poses = stage.run(records, cfg, SM, gps_interval_s=10)
                    xy = np.array([(p.north_m, p.east_m) for p in poses])
                    if n == 1:
                        base.append(xy)
                    m = min(len(xy), len(base[k]))
                    diffs.append(float(np.max(np.abs(xy[:m] - base[k][:m]))))
                    rms.append(horizontal_rms(poses, drive.truth))
                lines.append(
                    f"| {rate:.0f} Hz | {model_set} | {n} | {np.mean(rms):.3f} | "
                    f"{np.max(diffs):.3f} |"
                )
    lines.append("")


def consistency(lines: list[str], seeds: int) -> None:
    lines += [
        f"### NEES / NIS over {seeds} seeded simulated drives per model set",
        "",
        "240 s paper parking-lot drives (20 Hz RGA300CA, bias processes drawn as each model "
        "set assumes, white GPS 3 m and compass 0.5 deg), GPS every 1 s.  Average NEES per "
        "state (consistent: 1; required: within [0.5, 2]) and NIS / dof per measurement.",
        "",
        "| model set | " + " | ".join(f"NEES {s}" for s in STATES) + " | NIS | in [0.5, 2] |",
        "|---|" + "---|" * (len(STATES) + 2),
    ]
    for model_set in ("paper-rc", "paper-gm", "paper-ar", "full"):
        nees, nis, _ = run_seeds(model_set, range(seeds))
        ok = all(0.5 <= v <= 2.0 for v in nees)
        nis_text = ", ".join(f"{k} {v:.2f}" for k, v in nis.items())
        lines.append(
            f"| {model_set} | " + " | ".join(f"{v:.2f}" for v in nees) + f" | {nis_text} | "
            f"{'yes' if ok else 'NO'} |"
        )
    lines += [
        "",
        "NHC and ZUPT NIS are far below 1 on purpose: their stated noise (0.1 m/s, 0.01 m/s) "
        "is for a real car, the simulated one is on rails.",
        "",
    ]
    correlated_errors(lines, max(seeds // 2, 2))


def correlated_errors(lines: list[str], seeds: int) -> None:
    """The simulator's own GPS and compass (time-correlated errors): taken as white, then
    with the error states for them (gps_error_sigma_m, compass_error_sigma_deg)."""
    gps: dict[str, object] = {
        "gps_error_sigma_m": 3.5, "gps_error_tau_s": 60.0, "gps_position_sigma_m": 1.0,
        "error_states": True,  # paper-ar too (by default only full uses them)
    }  # fmt: skip
    both = {**gps, "compass_error_sigma_deg": 0.8, "compass_error_tau_s": 30.0,
            "compass_sigma_deg": 0.4}  # fmt: skip
    lines += [
        f"### Time-correlated GPS and compass errors ({seeds} seeded drives each)",
        "",
        "The same drives with the simulator's default low-cost GPS (3.5 m / 60 s "
        "Gauss-Markov + 1 m white per axis) and compass (residual deviation up to ~1 deg, "
        "which changes only with the heading, + 0.3 deg / 30 s Gauss-Markov + 0.4 deg "
        "white), GPS every 1 s.  'white': fixes and readings taken as independent (3 m, "
        "0.5 deg); 'GPS states': north/east GPS error states (`gps_error_sigma_m = 3.5`, "
        "`gps_error_tau_s = 60`, white part `gps_position_sigma_m = 1`); '+ compass "
        "state': a heading-error state too (`compass_error_sigma_deg = 0.8`, "
        "`compass_error_tau_s = 30`, white part `compass_sigma_deg = 0.4`).  paper-ar "
        "does not use the compass after its initial heading.",
        "",
        "| model set | error model | NEES north | NEES east | NEES v_n | NEES v_e | "
        "NEES heading | horiz. RMS (m) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    runs: tuple[tuple[str, str, dict[str, object]], ...] = (
        ("paper-ar", "white", {}),
        ("paper-ar", "GPS states", gps),
        ("full", "white", {}),
        ("full", "GPS states", gps),
        ("full", "GPS states + compass state", both),
    )
    for model_set, label, overrides in runs:
        nees, _, rms = run_seeds(model_set, range(seeds), correlated=True, **overrides)
        cells = " | ".join(f"{v:.2f}" for v in nees)
        lines.append(f"| {model_set} | {label} | {cells} | {rms:.2f} |")
    lines.append("")


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench filter")
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args(argv)
    lines = ["## Navigation filter (fusion.navigator)", ""]
    side_by_side(lines)
    decimation(lines, range(1, 3))
    consistency(lines, args.seeds)
    lines.append("Measured on a shared 2-core machine while other engineers were working.")
    text = "\n".join(lines)
    print(text)
    write_section("filter", text)
    return 0
