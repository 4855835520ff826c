"""The soak's verdict as Markdown (the ``soak`` section of RELIABILITY.md)."""

from __future__ import annotations

import statistics

from bench.soak.analysis import FaultOutcome, Verdict
from bench.soak.harness import SoakRun
from bench.soak.schedule import KINDS

WHAT = {
    "unplug": "port closed (USB adapter pulled), reopened after 1-3 s",
    "garbage": "burst of 50-2000 random bytes between two messages",
    "wrong-baud": "3-6 s of the port's own bytes as a reader at a wrong baud rate sees them",
    "pps-loss": "PPS line stops for 3-6 s",
    "gps-outage": "receiver reports no fix for 3-6 s (30-60 s of drive)",
    "broker": "mosquitto killed, restarted after 2-5 s",
    "clock-step": "host clock jumps forward 0.8-1.5 s (x speed in drive time; the simulator's"
    " clock model)",
    "sighup": "SIGHUP: recording rotated, log reopened",
}


def command(run: SoakRun) -> str:
    return (
        f"python -m bench soak --duration-s {run.duration_s:g} --speed {run.speed:g}"
        f" --seed {run.seed}"
    )


def _recovered(outcomes: list[FaultOutcome]) -> str:
    times = [o.recovered_s for o in outcomes if o.recovered_s is not None]
    if not times:
        return "no interruption" if outcomes[0].kind in ("garbage", "wrong-baud") else "-"
    if len(times) < len(outcomes):
        return f"{len(outcomes) - len(times)} never"
    return f"max {max(times):.1f} s (median {statistics.median(times):.1f} s)"


def _lost(kind: str, run: SoakRun, v: Verdict) -> str:
    if kind != "unplug":
        return "0 (outside disconnect windows)"
    per = {d: n for d, n in v.lost_inside.items() if n}
    inside = ", ".join(f"{d} {n}" for d, n in per.items()) or "0"
    return (
        f"inside the windows: {inside}; outside: 0"
        if not any(v.lost_outside.values())
        else (f"inside: {inside}; OUTSIDE: {v.lost_outside}")
    )


def markdown(run: SoakRun, v: Verdict, environment: str) -> str:
    cmd = command(run)
    files_ok = sum(
        f.ours_ok and f.ts_mode == "indexed" and f.ts_decode_errors == 0 and f.ts_counts_match
        for f in v.files
    )
    lines = [
        f"## Soak (`{cmd}`)",
        "",
        f"{run.duration_s:g} s of simulated driving (the paper's parking-lot route) at"
        f" x{run.speed:g} pace = {run.wall_s:.0f} s wall, seed {run.seed}: `memsnav run` as a"
        " subprocess with the config of `bench/soak/harness.py:soak_config` (the recorder's"
        " defaults: 0.5 s flush, fsync), the simulator on"
        " pseudo-terminals plus simulated PPS, a real mosquitto, faults one at a time on the"
        f" seeded schedule, then SIGKILL while the devices stream and `memsnav recover`."
        f" Taken on a shared machine ({environment}).",
        "",
        f"**Verdict: {'PASS' if v.ok else 'FAIL'}**"
        + ("" if v.ok else ": " + "; ".join(v.failures)),
        "",
        "| fault | what | injected | visible in the status while it lasted | recovered after"
        " it ended | samples lost | files valid |",
        "|---|---|---:|---|---|---|---|",
    ]
    for kind in KINDS:
        outcomes = [o for o in v.faults if o.kind == kind]
        if not outcomes:
            continue
        seen = sum(o.visible for o in outcomes)
        lines.append(
            f"| {kind} | {WHAT[kind]} | {len(outcomes)} | {seen}/{len(outcomes)}: "
            f"{outcomes[0].how} | {_recovered(outcomes)} | {_lost(kind, run, v)} |"
            f" {files_ok}/{len(v.files)} |"
        )
    kill = ", ".join(f"{d} {v.lost_at_kill[d]} ({v.kill_lost_s[d]:.2f} s)" for d in v.lost_at_kill)
    gap = max(v.kill_gap_s.values())
    lines += [
        f"| SIGKILL + `memsnav recover` | kill -9 while streaming | 1 | - (the process is gone;"
        f" the broker's last will says offline) | {len(run.recovered)} unfinished file(s)"
        f" recovered | at the kill: {kill}; newest recorded sample {gap:.2f} s before it |"
        f" {files_ok}/{len(v.files)} |",
        "",
        "Recovery times come from the status topic (one status every 0.5 s), so they are"
        " rounded up to that. Every fault is reproduced by the same command (the schedule is"
        " seeded); `pytest tests/reliability` runs the short version.",
        "",
        "Samples per device (sent = the simulator wrote the message's last byte to the pty;"
        " recorded = decoded records in the MCAP files, after recovery; a disconnect window runs"
        " from the unplug until the daemon has had 1.5 s to reopen the new port; samples due"
        " while the port was closed never reach a pty and are counted as never written). The"
        " run is cut at snapshots of the simulator's counters; before an unplug and before the"
        " kill the cut in the recorded arrival times is 0.25 s after the snapshot (what was"
        " written before may be read a little later, more under load). Lost at the SIGKILL is"
        " the balance: sent - recorded - lost in the unplug windows - lost outside. The exact"
        " cross-check needs no time cuts: the IMU's packet timer and the GPS fix time number"
        " the samples, and every hole in that numbering must fall in a disconnect window or at"
        " the kill:",
        "",
        "| device | sent | recorded | lost outside disconnect windows | holes in the device's"
        " own numbering outside them | lost inside them (in flight + never written) | lost at"
        " the SIGKILL |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for d in v.sent:
        never = sum(p.never_written for p in v.pieces if p.device == d and p.inside == "unplug")
        lines.append(
            f"| {d} | {v.sent[d]:,} | {v.recorded[d]:,} | {v.lost_outside[d]} |"
            f" {v.gaps_outside[d] if d != 'compass' else 'n/a (no counter)'} |"
            f" {v.lost_inside[d] - never} + {never} | {v.lost_at_kill[d]}"
            f" ({v.kill_lost_s[d]:.2f} s) |"
        )
    rss = v.rss_mb
    lines += [
        "",
        f"Daemon RSS: {rss.get('start', 0):.1f} MB at the start, {rss.get('minute5', 0):.1f} MB"
        f" at minute 5 of the drive, {rss.get('end', 0):.1f} MB at the end"
        f" (max {rss.get('max', 0):.1f} MB): **{v.rss_growth_pct:+.1f} %** from minute 5 to the"
        + " end"
        + (f" ({rss['wall_minute5']:.1f} MB at wall minute 5)." if "wall_minute5" in rss else "."),
        f"Daemon CPU: {v.cpu_pct_mean:.0f} % of one core on average, {v.cpu_pct_max:.0f} % in"
        " the busiest second (psutil, user + system).",
        f"Daemon log (stderr): {v.tracebacks} tracebacks, {len(v.error_lines)} ERROR lines;"
        f" recorder drops {v.recording_drops}.",
        "",
        "Files, each read by our reader and by the independent TypeScript reader"
        " (`@mcap/core`, `tests/mcapjs/count.js`):",
        "",
        "| file | messages | our reader | TS reader | TS decode errors | per-channel counts"
        " agree |",
        "|---|---:|---|---|---:|---|",
    ]
    for f in v.files:
        lines.append(
            f"| {f.path} | {f.messages:,} | {'ok' if f.ours_ok else f.ours_error} | {f.ts_mode} |"
            f" {f.ts_decode_errors} | {'yes' if f.ts_counts_match else 'NO'} |"
        )
    lines += ["", "Every fault injected:", "", "| at (s) | fault | device | lasted (s) | status"
              " showed | recovered after (s) |", "|---:|---|---|---:|---|---:|"]  # fmt: skip
    for o in v.faults:
        back = "-" if o.recovered_s is None else f"{o.recovered_s:.1f}"
        lines.append(
            f"| {o.start_s:.1f} | {o.kind} | {o.device or '-'} | {o.duration_s:.1f} |"
            f" {'yes' if o.visible else 'NO'}: {o.how} | {back} |"
        )
    return "\n".join(lines)
