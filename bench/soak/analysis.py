"""Judge a soak run: samples sent vs recorded, files valid, faults in the status, RSS, CPU, log.

Sample accounting per device: the run's time line is cut at the snapshots
the injector took (right before each unplug, once the daemon had had time to
reopen, 1 s before the SIGKILL and at it).  For each piece, the samples the
simulator *sent* (their last byte reached the pty: ``LiveSimulator.sent``)
are compared with the samples *recorded* (decoded records in the MCAP files
whose arrival time falls in the piece).  Pieces inside a disconnect window
may lose samples (bytes in flight when the port went away); every other
piece must lose none.  Samples due while a port was closed never reach a pty:
the simulator counts them in ``lost``, reported beside.
"""

from __future__ import annotations

import bisect
import itertools
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.soak.harness import Injected, Snapshot, SoakRun
from bench.soak.schedule import Fault
from drivers.records import CompassReading, GpsFix, ImuSample
from recorder.mcapscan import is_finished
from recorder.reader import read_messages
from replay.sim.clock import NS
from tests.support.mcapjs import channel_counts, read_mcaps

Sample = ImuSample | GpsFix | CompassReading
SAMPLE_TYPES: dict[str, type[Sample]] = {
    "imu": ImuSample,
    "gps": GpsFix,
    "compass": CompassReading,
}
Status = dict[str, Any]


@dataclass
class Piece:
    device: str
    start_ns: int
    end_ns: int
    inside: str  # "" outside any window; else "unplug" or "kill"
    sent: int
    recorded: int
    never_written: int  # simulator's lost counter over the piece (closed port, overrun)

    @property
    def missing(self) -> int:
        return self.sent - self.recorded


@dataclass
class FileCheck:
    path: str
    ours_ok: bool
    ours_error: str
    ts_mode: str
    ts_decode_errors: int
    ts_counts_match: bool
    finished: bool
    messages: int


@dataclass
class FaultOutcome:
    kind: str
    device: str
    start_s: float
    duration_s: float
    visible: bool
    how: str  # what the status said
    recovered_s: float | None  # fault undone -> status normal again
    detail: str = ""


@dataclass
class Verdict:
    pieces: list[Piece]
    files: list[FileCheck]
    faults: list[FaultOutcome]
    sent: dict[str, int]
    recorded: dict[str, int]
    lost_outside: dict[str, int]
    lost_inside: dict[str, int]
    lost_at_kill: dict[str, int]
    gaps_outside: dict[str, int]  # holes in the IMU's / GPS's own numbering outside windows
    kill_gap_s: dict[str, float]  # SIGKILL - newest recorded sample
    kill_lost_s: dict[str, float]  # samples lost at the kill / the device's sample rate
    rss_mb: dict[str, float]
    rss_growth_pct: float
    cpu_pct_mean: float
    cpu_pct_max: float
    tracebacks: int
    error_lines: list[str]
    recording_drops: int
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures


# ---- samples ----------------------------------------------------------------------------


def recorded_samples(mcaps: list[Path]) -> dict[str, list[Sample]]:
    """Every device's decoded samples, in recording order, across the files."""
    out: dict[str, list[Sample]] = {name: [] for name in SAMPLE_TYPES}
    for path in mcaps:
        for message in read_messages(path):
            port = message.topic.split("/")[1] if message.topic.count("/") == 2 else ""
            kind = SAMPLE_TYPES.get(port)
            if kind is not None and isinstance(message.record, kind):
                out[port].append(message.record)
    return out


def _identity(sample: Sample) -> int | None:
    """What numbers a device's samples in sequence: the IMU's timer, the fix's GPS time."""
    if isinstance(sample, ImuSample):
        return sample.timer_raw
    if isinstance(sample, GpsFix):
        return sample.time_utc_ns
    return None  # the HMR3300's heading lines carry no counter


def sequence_gaps(samples: list[Sample]) -> list[int]:
    """Arrival times of the samples that follow a hole in the device's own numbering.

    IMU: consecutive packets' timers differ by one sample period (mod 2^16, the most
    common step); GPS: consecutive fixes are one second apart.  Exact, whatever the
    read latency: a check of the counts that needs no time boundaries.
    """
    ids = [_identity(x) for x in samples]
    if not ids or any(i is None for i in ids):
        return []
    steps = [
        (b - a) % 65536 if isinstance(samples[0], ImuSample) else b - a
        for a, b in itertools.pairwise(i for i in ids if i is not None)
    ]
    if not steps:
        return []
    usual = max(set(steps), key=steps.count)
    slack = usual // 50  # the IMU's timer step rounds to whole ticks: +-1 of ~2245
    return [
        samples[k + 1].stamp.arrival_ns for k, step in enumerate(steps) if abs(step - usual) > slack
    ]


READ_LAG_NS = 250_000_000  # a byte written at T may be read (stamped) up to this much later


def _boundary_ns(snapshot: Snapshot, starts: str) -> int:
    """Where a snapshot cuts the recorded samples' arrival times.

    Before an unplug and before the kill, the samples the simulator had written may be
    read a little later (the daemon lags, more under load): they belong to the piece
    before, so the cut moves READ_LAG_NS later (nothing new is written to a port being
    closed; before the kill this counts a prompt reader's samples of the last 0.25 s as
    lost at the kill, the conservative side).  Elsewhere the cut is the snapshot itself
    (a lagging reader then moves samples into the later piece: a surplus, never a loss).
    """
    return snapshot.at_ns + (READ_LAG_NS if starts in ("unplug", "kill") else 0)


def _count(arrivals: list[int], start_ns: int, end_ns: int) -> int:
    return bisect.bisect_left(arrivals, end_ns) - bisect.bisect_left(arrivals, start_ns)


def pieces(run: SoakRun, arrivals: dict[str, list[int]]) -> list[Piece]:
    start = Snapshot(run.start_ns, dict.fromkeys(SAMPLE_TYPES, 0), dict.fromkeys(SAMPLE_TYPES, 0))
    out = []
    for device in SAMPLE_TYPES:
        marks: list[tuple[Snapshot, str]] = [(start, "")]  # (snapshot, kind of piece it starts)
        for done in run.injected:
            if done.fault.kind == "unplug" and done.fault.device == device:
                assert done.before is not None and done.after is not None
                marks += [(done.before, "unplug"), (done.after, "")]
        marks += [(run.before_kill, "kill"), (run.at_kill, "end")]
        for (a, inside), (b, after) in itertools.pairwise(marks):
            out.append(
                Piece(
                    device=device,
                    start_ns=a.at_ns,
                    end_ns=b.at_ns,
                    inside=inside,
                    sent=b.sent[device] - a.sent[device],
                    recorded=_count(
                        arrivals[device], _boundary_ns(a, inside), _boundary_ns(b, after)
                    ),
                    never_written=b.lost[device] - a.lost[device],
                )
            )
    return out


# ---- files ------------------------------------------------------------------------------


def check_files(mcaps: list[Path]) -> list[FileCheck]:
    reports = read_mcaps(mcaps, timeout_s=600) if mcaps else []
    checks = []
    for path, report in zip(mcaps, reports, strict=True):
        ours: dict[str, int] = {}
        error = ""
        try:
            for message in read_messages(path):
                ours[message.topic] = ours.get(message.topic, 0) + 1
        except Exception as exc:  # a reader failure is a finding, reported
            error = f"{type(exc).__name__}: {exc}"
        decode_errors = sum(c.get("decodeErrors", 0) for c in report["channels"].values())
        checks.append(
            FileCheck(
                path=path.name,
                ours_ok=not error,
                ours_error=error,
                ts_mode=str(report.get("mode")),
                ts_decode_errors=decode_errors,
                ts_counts_match=channel_counts(report) == ours,
                finished=is_finished(path),
                messages=sum(ours.values()),
            )
        )
    return checks


# ---- faults in the status ---------------------------------------------------------------


def _bad_bytes(s: Status, device: str) -> int:
    port = s["ports"][device]
    return int(port["rejected"]) + int(port["bytes_dropped"])


def _first_after(
    statuses: list[tuple[int, Status]], t: int, good: Callable[[Status], bool]
) -> float | None:
    for when, s in statuses:
        if when >= t and good(s):
            return (when - t) / NS
    return None


@dataclass
class _Window:
    """What a fault's check sees: the live statuses before, during and after it."""

    start_ns: int
    end_ns: int
    before: Status | None  # the last status received before the fault
    during: list[Status]  # received from its start to MARGIN_NS after its end
    live: list[tuple[int, Status]]  # every status, with its arrival time
    recorded: list[tuple[int, Status]]  # /status of the recordings

    def lasting(self) -> list[Status]:
        """Received while the fault lasted."""
        return [s for t, s in self.live if self.start_ns <= t <= self.end_ns]


MARGIN_NS = round(1.5 * NS)  # two status intervals + delivery
Check = tuple[bool, str, float | None]  # visible, how, recovered this long after the fault


def _session(s: Status, device: str) -> dict[str, Any]:
    return dict(s["ports"][device]["session"])


def _unplug(f: Fault, w: _Window) -> Check:
    down = [s for s in w.lasting() if _session(s, f.device)["state"] != "open"]
    opens = _session(w.before, f.device)["opens"] if w.before else 1

    def reopened(s: Status) -> bool:
        session = _session(s, f.device)
        return bool(session["opens"] > opens and session["state"] == "open")

    back = _first_after(w.live, w.end_ns, reopened)
    state = _session(down[0], f.device)["state"] if down else None
    return bool(down), f"ports.{f.device}.session.state = {state!r}", back


def _bad_input(f: Fault, w: _Window) -> Check:
    base = _bad_bytes(w.before, f.device) if w.before else 0
    grew = [s for s in w.during if _bad_bytes(s, f.device) > base]
    last = _bad_bytes(grew[-1], f.device) if grew else base
    return bool(grew), f"ports.{f.device} rejected + bytes_dropped {base} -> {last}", None


def _pps(f: Fault, w: _Window) -> Check:
    missing = [s for s in w.lasting() if s["pps"]["missing"]]
    back = _first_after(w.live, w.end_ns, lambda s: not s["pps"]["missing"])
    return bool(missing), "pps.missing = true" if missing else "not shown", back


def _gps_fixes(s: Status, key: str) -> int:
    return int(s["filter"][key].get("GpsFix", 0))


def _gps_outage(f: Fault, w: _Window) -> Check:
    base = _gps_fixes(w.before, "rejected_updates") if w.before else 0
    grew = [s for s in w.during if _gps_fixes(s, "rejected_updates") > base]
    at_end = [s for t, s in w.live if t <= w.end_ns]
    used = _gps_fixes(at_end[-1], "updates") if at_end else 0
    back = _first_after(w.live, w.end_ns, lambda s: _gps_fixes(s, "updates") > used)
    how = "filter.rejected_updates.GpsFix grows (no-fix epochs)" if grew else "not shown"
    return bool(grew), how, back


def _broker(f: Fault, w: _Window) -> Check:
    # Nothing reaches a broker that is down: the status the daemon kept for it (only
    # the newest waits) comes first after the restart and must say so; the recording's
    # /status holds every status of the outage.
    after = [s for t, s in w.live if t >= w.end_ns]
    first = after[0] if after else None
    told = first is not None and (
        not first["mqtt"]["connected"] or any(e["event"] == "broker-lost" for e in first["events"])
    )
    rec = [s for t, s in w.recorded if w.start_ns + NS // 2 <= t <= w.end_ns and "mqtt" in s]
    down = bool(rec) and all(not s["mqtt"]["connected"] for s in rec)
    back = _first_after(w.live, w.end_ns, lambda s: bool(s["mqtt"]["connected"]))
    shown = first["mqtt"]["connected"] if first else None
    how = (
        f"first status after the restart: connected={shown}, broker-lost event; "
        f"recorded /status: {len(rec)} statuses with connected=false"
    )
    return told and down, how, back


def _restarts(s: Status) -> int:
    """The timebase starting its line again: NMEA-only restarts, PPS reacquisitions."""
    c = s["clock"]
    return int(c.get("nmea_restarts", 0)) + int(c["reacquisitions"])


def _clock_step(f: Fault, w: _Window) -> Check:
    base = _restarts(w.before) if w.before else 0
    seen = [s for s in w.during if _restarts(s) > base]
    if not seen:
        return False, "clock unchanged", None
    c = seen[0]["clock"]
    how = (
        f"clock.nmea_restarts {c.get('nmea_restarts')}, reacquisitions {c['reacquisitions']}"
        f" (quality {c['quality']})"
    )
    return True, how, _first_after(w.live, w.start_ns, lambda s: _restarts(s) > base)


def _sighup(f: Fault, w: _Window) -> Check:
    files = len(w.before["recorder"]["files"]) if w.before else 0
    new = [s for s in w.during if len(s["recorder"]["files"]) > files]
    now = len(new[0]["recorder"]["files"]) if new else files
    return bool(new), f"recorder.files {files} -> {now}", None


CHECKS: dict[str, Callable[[Fault, _Window], Check]] = {
    "unplug": _unplug,
    "garbage": _bad_input,
    "wrong-baud": _bad_input,
    "pps-loss": _pps,
    "gps-outage": _gps_outage,
    "broker": _broker,
    "clock-step": _clock_step,
    "sighup": _sighup,
}


def fault_outcomes(run: SoakRun, recorded: list[tuple[int, Status]]) -> list[FaultOutcome]:
    live = [(t, s) for t, s in run.statuses if "ports" in s]
    out = []
    for done in run.injected:
        f, a, b = done.fault, done.start_ns, done.end_ns
        before = [s for t, s in live if t < a]
        during = [s for t, s in live if a <= t <= b + MARGIN_NS]
        window = _Window(a, b, before[-1] if before else None, during, live, recorded)
        visible, how, back = CHECKS[f.kind](f, window)
        start_s, duration_s = (a - run.start_ns) / NS, (b - a) / NS
        out.append(
            FaultOutcome(f.kind, f.device, start_s, duration_s, visible, how, back, done.detail)
        )
    return out


def recorded_statuses(run: SoakRun) -> list[tuple[int, Status]]:
    """/status from the recordings, on the monotonic scale (uptime -> daemon start)."""
    out = []
    for path in run.mcaps:
        for message in read_messages(path, topics=["/status"]):
            if isinstance(message.record, dict):
                out.append(message.record)
    if not out or not run.statuses:
        return []
    # map uptime_s to monotonic through a live status seen with its arrival time
    t_live, s_live = next((t, s) for t, s in run.statuses if "uptime_s" in s)
    started_ns = t_live - round(float(s_live["uptime_s"]) * NS)
    return [(started_ns + round(float(s["uptime_s"]) * NS), s) for s in out if "uptime_s" in s]


# ---- the verdict ------------------------------------------------------------------------


def judge(run: SoakRun) -> Verdict:
    samples = recorded_samples(run.mcaps)
    arrivals = {d: sorted(x.stamp.arrival_ns for x in xs) for d, xs in samples.items()}
    cut = pieces(run, arrivals)
    files = check_files(run.mcaps)
    faults = fault_outcomes(run, recorded_statuses(run))
    devices = list(SAMPLE_TYPES)
    outside = [p for p in cut if not p.inside]
    lost_outside = {
        d: max(0, sum(p.missing + p.never_written for p in outside if p.device == d))
        for d in devices
    }
    gaps_outside = {
        d: _gaps_outside(samples[d], [p for p in cut if p.device == d]) for d in devices
    }
    lost_inside = {
        d: sum(p.missing + p.never_written for p in cut if p.device == d and p.inside == "unplug")
        for d in devices
    }
    kill = {d: next(p for p in cut if p.device == d and p.inside == "kill") for d in devices}
    # The balance: every sample sent and not recorded was lost in an unplug window, outside
    # (must be none) or at the kill; no time cut is needed for the last one.
    in_flight = {
        d: sum(p.missing for p in cut if p.device == d and p.inside == "unplug") for d in devices
    }
    lost_at_kill = {
        d: max(0, run.at_kill.sent[d] - len(arrivals[d]) - in_flight[d] - lost_outside[d])
        for d in devices
    }
    rate = {d: kill[d].sent / ((kill[d].end_ns - kill[d].start_ns) / NS) for d in devices}
    kill_lost_s = {d: lost_at_kill[d] / rate[d] if rate[d] else 0.0 for d in devices}
    kill_gap_s = {
        d: (run.kill_ns - arrivals[d][-1]) / NS if arrivals[d] else float("nan") for d in devices
    }
    rss, growth = _rss(run)
    cpu_mean, cpu_max = _cpu(run)
    tracebacks = run.log_text.count("Traceback")
    errors = [ln for ln in run.log_text.splitlines() if re.search(r" (ERROR|CRITICAL) ", ln)]
    drops = max(
        (int(s["recorder"]["dropped"]) for _, s in run.statuses if "recorder" in s), default=0
    )
    verdict = Verdict(
        pieces=cut, files=files, faults=faults,
        sent={d: run.at_kill.sent[d] for d in devices},
        recorded={d: len(arrivals[d]) for d in devices},
        lost_outside=lost_outside, lost_inside=lost_inside, lost_at_kill=lost_at_kill,
        gaps_outside=gaps_outside,
        kill_gap_s=kill_gap_s, kill_lost_s=kill_lost_s, rss_mb=rss, rss_growth_pct=growth,
        cpu_pct_mean=cpu_mean, cpu_pct_max=cpu_max, tracebacks=tracebacks,
        error_lines=errors, recording_drops=drops,
    )  # fmt: skip
    verdict.failures = _failures(run, verdict)
    return verdict


def _gaps_outside(samples: list[Sample], device_pieces: list[Piece]) -> int:
    """Holes in the device's numbering not explained by one of its windows."""
    windows = [(p.start_ns, p.end_ns + READ_LAG_NS) for p in device_pieces if p.inside]
    return sum(not any(a <= t <= b for a, b in windows) for t in sequence_gaps(samples))


def _failures(run: SoakRun, v: Verdict) -> list[str]:
    fail = []
    if run.returncode is not None:
        fail.append(f"the daemon exited ({run.returncode}) before the SIGKILL")
    if run.sim_error:
        fail.append(f"the simulator failed: {run.sim_error}")
    for d, n in v.lost_outside.items():
        if n:
            fail.append(f"{d}: {n} samples lost outside the disconnect windows")
    for d, n in v.gaps_outside.items():
        if n:
            fail.append(f"{d}: {n} holes in the device's numbering outside the windows")
    for d, s in v.kill_lost_s.items():
        if s > 1.0 or v.kill_gap_s[d] > 1.0:
            fail.append(
                f"{d}: {s:.2f} s of samples lost at the SIGKILL"
                f" (newest recorded {v.kill_gap_s[d]:.2f} s old)"
            )
    for f in v.files:
        if not (
            f.ours_ok
            and f.ts_mode == "indexed"
            and f.ts_decode_errors == 0
            and f.ts_counts_match
            and f.finished
        ):
            fail.append(
                f"{f.path}: not valid (ours: {f.ours_error or 'ok'}; TS reader: {f.ts_mode},"
                f" {f.ts_decode_errors} decode errors, counts match: {f.ts_counts_match})"
            )
    if len(v.files) < 2:
        fail.append("SIGHUP rotations left fewer than 2 files")
    if v.rss_growth_pct >= 10.0:
        fail.append(f"RSS grew {v.rss_growth_pct:.1f} % from minute 5 to the end")
    if v.tracebacks:
        fail.append(f"{v.tracebacks} tracebacks in the daemon's log")
    for fault in v.faults:
        if not fault.visible:
            fail.append(
                f"{fault.kind} {fault.device} at {fault.start_s:.1f} s not visible in the status"
                f" ({fault.how})"
            )
    return fail


def _rss(run: SoakRun) -> tuple[dict[str, float], float]:
    samples = [s for s in run.resources if s[0] < run.kill_ns]
    if not samples:
        return {}, float("nan")
    minute5_ns = run.start_ns + round(300 / run.speed * NS)  # minute 5 of the drive
    at5 = next((s for s in samples if s[0] >= minute5_ns), samples[-1])
    wall5 = next((s for s in samples if s[0] >= run.start_ns + 300 * NS), None)
    mb = 1 / (1 << 20)
    rss = {
        "start": samples[0][1] * mb,
        "minute5": at5[1] * mb,
        "end": samples[-1][1] * mb,
        "max": max(s[1] for s in samples) * mb,
    }
    if wall5 is not None:
        rss["wall_minute5"] = wall5[1] * mb
    return rss, (samples[-1][1] - at5[1]) / at5[1] * 100.0


def _cpu(run: SoakRun) -> tuple[float, float]:
    s = [x for x in run.resources if x[0] < run.kill_ns]
    if len(s) < 2:
        return float("nan"), float("nan")
    mean = (s[-1][2] - s[0][2]) / ((s[-1][0] - s[0][0]) / NS) * 100
    peak = max((b[2] - a[2]) / ((b[0] - a[0]) / NS) * 100 for a, b in itertools.pairwise(s))
    return mean, peak


def injected_by_kind(injected: list[Injected]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for done in injected:
        counts[done.fault.kind] = counts.get(done.fault.kind, 0) + 1
    return counts
