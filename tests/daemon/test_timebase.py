"""Timebase on simulated data: host 50 ppm fast, PPS jitter 5 us, serial jitter 2 ms."""

from __future__ import annotations

import bisect
import datetime as dt
import math
import random
import sys
import threading
from collections import deque

from hypothesis import given, settings
from hypothesis import strategies as st

from daemon.arrival import PeriodicSmoother
from daemon.timebase import MAX_RATE_ERROR, Timebase, TimebaseConfig, _Line, _offset_only
from drivers.gpstime import GPS_EPOCH_UTC_NS, NS_PER_S, WEEK_NS, utc_datetime_to_ns
from drivers.records import GpsTimeMark, PpsEdge, Stamp, TimeQuality
from tests.daemon.clocksim import ClockSim


def _gps_ns(date: tuple[int, int, int, int, int], s: float, leap: int) -> int:
    utc = utc_datetime_to_ns(dt.datetime(*date, tzinfo=dt.UTC))
    return utc + round(s * NS_PER_S) - GPS_EPOCH_UTC_NS + leap * NS_PER_S


def run_sim(sim: ClockSim, config: TimebaseConfig | None = None) -> dict[str, list[tuple]]:
    """Feed the simulation through Timebase + smoother like the pipeline does."""
    tb = Timebase(config or TimebaseConfig())
    smoother = PeriodicSmoother()
    out: dict[str, list[tuple]] = {"imu": [], "edges": []}
    for ev in sim.events():
        if ev.kind == "pps":
            assert ev.edge is not None
            if tb.pps(ev.edge):
                assert tb.last_edge_gps_s is not None
                out["edges"].append((ev.edge.host_ns, tb.last_edge_gps_s))
        elif ev.kind == "mark":
            assert ev.mark is not None
            tb.time_mark(ev.mark, ev.mark_first_byte_ns)
        else:
            measured, _ = smoother.update(ev.imu_first_byte_ns - sim.imu_latency_ns)
            found = tb.to_utc(measured)
            if found is None:
                continue
            utc, quality, sigma = found
            since = (ev.true_gps_ns - sim.start_gps_ns) / NS_PER_S
            out["imu"].append((since, utc - sim.utc_of(ev.true_gps_ns), quality, sigma))
    # Labels in UTC with what the receiver has said by the end (a future leap second
    # is known only once the receiver states it).
    out["edges"] = [(h, tb.gps_to_utc(sec * NS_PER_S)) for h, sec in out["edges"]]
    out["tb"] = [(tb,)]
    return out


def _rms(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))


START = _gps_ns((2026, 3, 10, 12, 0), 0.3, 18)


def test_time_error_rms_with_pps_within_100_us() -> None:
    sim = ClockSim(start_gps_ns=START, duration_s=90)
    out = run_sim(sim)
    locked = [(err, s) for t, err, q, s in out["imu"] if t > 10 and q == TimeQuality.PPS_LOCKED]
    assert len(locked) > 1500
    rms = _rms([err for err, _ in locked])
    assert rms <= 100_000, f"RMS {rms / 1e3:.1f} us"
    # The stated sigma is of the right order (not claiming nanoseconds, not milliseconds).
    sigmas = sorted(s for _, s in locked)
    assert 1_000 <= sigmas[len(sigmas) // 2] <= 300_000


def test_host_rate_is_measured() -> None:
    sim = ClockSim(start_gps_ns=START, duration_s=40)
    out = run_sim(sim)
    tb = out["tb"][0][0]
    state = tb.state(sim.host(START + 40 * NS_PER_S))
    # utc = epoch + dh * (1 + rate_ppb 1e-9): a host 50 ppm fast needs -50 ppm.
    assert abs(state.rate_ppb - (-50e3 / 1.00005)) < 300
    assert state.quality == TimeQuality.PPS_LOCKED


def test_error_after_60_s_of_pps_loss_within_1_ms() -> None:
    sim = ClockSim(start_gps_ns=START, duration_s=110, pps_gap=(40.0, 200.0))
    out = run_sim(sim)
    late = [(err, q, s) for t, err, q, s in out["imu"] if 95 <= t <= 101]
    assert late, "no samples 55-61 s after the loss"
    assert all(q == TimeQuality.PPS_HOLDOVER for _, q, _ in late)
    worst = max(abs(err) for err, _, _ in late)
    assert worst <= 1_000_000, f"worst {worst / 1e3:.1f} us"
    # Holdover states a growing uncertainty.
    early_sigma = next(s for t, _, q, s in out["imu"] if t > 43 and q == TimeQuality.PPS_HOLDOVER)
    assert late[-1][2] > early_sigma


def test_pps_restored_relocks() -> None:
    sim = ClockSim(start_gps_ns=START, duration_s=100, pps_gap=(30.0, 70.0))
    out = run_sim(sim)
    after = [(err, q) for t, err, q, _ in out["imu"] if t > 75]
    assert all(q == TimeQuality.PPS_LOCKED for _, q in after)
    assert _rms([e for e, _ in after]) <= 100_000


def test_host_clock_step_is_reacquired() -> None:
    # A VM pause or suspend: host time jumps 0.3 s against GPS time at 30 s.
    sim = ClockSim(start_gps_ns=START, duration_s=60, host_step=(30.0, 300_000_000))
    out = run_sim(sim)
    tb = out["tb"][0][0]
    assert tb.stats.reacquisitions == 1
    assert tb.stats.pps_rejected["off-line"] == TimebaseConfig().reacquire_after
    after = [err for t, err, q, _ in out["imu"] if t > 45 and q == TimeQuality.PPS_LOCKED]
    assert len(after) > 200
    assert _rms(after) <= 100_000
    _edge_labels_ok_after(sim, out, 40.0)


def _edge_labels_ok_after(sim: ClockSim, out: dict[str, list[tuple]], since_s: float) -> None:
    checked = 0
    for host_ns, utc in out["edges"]:
        if host_ns < sim.host(sim.start_gps_ns + since_s * 1e9):
            continue
        true_gps = sim.start_gps_ns + since_s * NS_PER_S
        while sim.host(true_gps + NS_PER_S // 2) < host_ns:
            true_gps += NS_PER_S
        sec = (true_gps + NS_PER_S // 2) // NS_PER_S * NS_PER_S
        assert abs(utc - sim.utc_of(sec)) < 100_000
        checked += 1
    assert checked >= 15


def test_nmea_only_states_its_larger_uncertainty() -> None:
    sim = ClockSim(start_gps_ns=START, duration_s=40, pps_gap=(0.0, 1e9))
    cfg = TimebaseConfig(nmea_delay_ms=175.0, nmea_sigma_ms=50.0)
    out = run_sim(sim, cfg)
    samples = [(err, q, s) for t, err, q, s in out["imu"] if t > 5]
    assert all(q == TimeQuality.NMEA_ONLY for _, q, _ in samples)
    # 50 ms, and 0.5 ms more per second since the last mark (a host clock off by 500 ppm)
    assert all(50_000_000 <= s <= 50_600_000 for _, _, s in samples)
    assert _rms([e for e, _, _ in samples]) < 50_000_000


def _feed(
    tb: Timebase,
    seconds: range,
    mark_offset_s: int = 0,
    late_s: float = 0.15,
    edge_s: float = 0.0,
) -> None:
    """Seconds on a host clock 100 ppm fast: each second's time mark late_s after its
    start (stating mark_offset_s more than the truth) and its PPS edge edge_s after it
    (0: on the second; a trailing edge later), handed over in the order they come."""
    utc0 = utc_datetime_to_ns(dt.datetime(2026, 5, 1, 10, 0, tzinfo=dt.UTC))
    for k in seconds:
        host = 10**12 + round(k * NS_PER_S * (1 + 100e-6))
        edge = PpsEdge(host_ns=host + round(edge_s * NS_PER_S), sequence=k, source="t")
        mark = GpsTimeMark(Stamp(host), "t", utc0 + (k + mark_offset_s) * NS_PER_S)
        mark_host = host + round(late_s * NS_PER_S)
        if edge_s > late_s:
            tb.time_mark(mark, mark_host)
            tb.pps(edge)
        else:
            tb.pps(edge)
            tb.time_mark(mark, mark_host)


def _error_s(tb: Timebase, k: int) -> float:
    utc0 = utc_datetime_to_ns(dt.datetime(2026, 5, 1, 10, 0, tzinfo=dt.UTC))
    host = 10**12 + round((k + 0.5) * NS_PER_S * (1 + 100e-6))
    found = tb.to_utc(host)
    assert found is not None
    return (found[0] - (utc0 + round((k + 0.5) * NS_PER_S))) / NS_PER_S


def test_a_line_labelled_a_second_off_at_its_start_is_relabelled() -> None:
    # A cold receiver states a wrong second (a default leap count) while the PPS line
    # locks; once its messages are right, they disagree alike at every edge: the line
    # was kept wrong for good (a whole second off with a microsecond sigma)
    tb = Timebase(TimebaseConfig())
    _feed(tb, range(30), mark_offset_s=-3)
    assert abs(_error_s(tb, 29) + 3.0) < 1e-3  # locked 3 s off, as the receiver said
    _feed(tb, range(30, 60))
    assert tb.stats.relabels == 1
    assert abs(_error_s(tb, 59)) < 1e-4
    assert tb.to_utc(10**12)[1] == TimeQuality.PPS_LOCKED  # type: ignore[index]


def test_one_time_mark_far_in_the_future_does_not_freeze_the_marks() -> None:
    # a date corrupted past its checksum (or a receiver restarting ahead): the marks
    # after it were all dropped as "the same second again" until true time passed it
    tb = Timebase(TimebaseConfig())
    _feed(tb, range(20))
    utc0 = utc_datetime_to_ns(dt.datetime(2026, 5, 1, 10, 0, tzinfo=dt.UTC))
    tb.time_mark(GpsTimeMark(Stamp(0), "t", utc0 + 10 * 365 * 86400 * NS_PER_S), 10**12)
    marks = tb.stats.marks
    _feed(tb, range(20, 40))
    assert tb.stats.marks == marks + 20
    assert tb._marks[-1][1] > 0 and abs(_error_s(tb, 39)) < 1e-4
    assert tb.stats.pps_rejected.get("fix-too-old", 0) == 0


def test_nmea_only_sigma_grows_while_no_marks_come() -> None:
    tb = Timebase(TimebaseConfig(nmea_sigma_ms=100.0))
    utc0 = utc_datetime_to_ns(dt.datetime(2026, 5, 1, 10, 0, tzinfo=dt.UTC))
    for k in range(30):
        host = 10**12 + k * NS_PER_S
        tb.time_mark(GpsTimeMark(Stamp(host), "t", utc0 + k * NS_PER_S), host + 175_000_000)
    last = 10**12 + 29 * NS_PER_S + 175_000_000
    fresh, stale = tb.to_utc(last), tb.to_utc(last + 600 * NS_PER_S)
    assert fresh is not None and stale is not None
    assert fresh[2] == 100_000_000
    assert stale[2] == 100_000_000 + round(MAX_RATE_ERROR * 600 * NS_PER_S)  # +300 ms


def _edge_labels_ok(sim: ClockSim) -> list[tuple[int, int]]:
    out = run_sim(sim)
    edges = out["edges"]
    assert len(edges) >= sim.duration_s - 3
    for host_ns, utc in edges:
        # Each accepted edge is labelled with the UTC of the true second it marks.
        true_gps = round((host_ns - sim.host(sim.start_gps_ns)) / (1 + sim.host_ppm * 1e-6))
        true_gps = (sim.start_gps_ns + true_gps + NS_PER_S // 2) // NS_PER_S * NS_PER_S
        assert abs(utc - sim.utc_of(true_gps)) < 100_000, (utc, sim.utc_of(true_gps))
    return edges


def test_labels_across_utc_midnight_nmea() -> None:
    start = _gps_ns((2026, 7, 14, 23, 59), 40.5, 18)
    _edge_labels_ok(ClockSim(start_gps_ns=start, duration_s=40, mark_style="utc"))


def test_labels_across_gps_week_rollover() -> None:
    week_end = 2400 * WEEK_NS
    sim = ClockSim(start_gps_ns=week_end - 20 * NS_PER_S + 300_000_000, duration_s=40)
    edges = _edge_labels_ok(sim)
    utcs = [u for _, u in edges]
    assert sim.utc_of(week_end) in utcs


def test_labels_across_a_receiver_stated_leap_second() -> None:
    # A future leap second the built-in table does not know: the receiver states it.
    leap_gps_s = _gps_ns((2026, 12, 31, 23, 59), 59, 18) // NS_PER_S + 1  # 23:59:60
    start = (leap_gps_s - 20) * NS_PER_S + 400_000_000
    sim = ClockSim(start_gps_ns=start, duration_s=40, leap_change_gps_s=leap_gps_s + 1)
    edges = _edge_labels_ok(sim)
    utcs = [u for _, u in edges]
    midnight = utc_datetime_to_ns(dt.datetime(2027, 1, 1, tzinfo=dt.UTC))
    # 23:59:59, then the leap second (POSIX repeats 00:00:00), then 00:00:00, 00:00:01.
    assert utcs.count(midnight) == 2
    assert midnight - NS_PER_S in utcs and midnight + NS_PER_S in utcs


def test_labels_across_the_2016_leap_second_with_nmea_utc() -> None:
    # NMEA states UTC only; the built-in table knows 2016-12-31T23:59:60.
    leap_gps_s = _gps_ns((2016, 12, 31, 23, 59), 59, 17) // NS_PER_S + 1
    start = (leap_gps_s - 20) * NS_PER_S + 400_000_000
    sim = ClockSim(
        start_gps_ns=start,
        duration_s=40,
        mark_style="utc",
        leap_seconds=17,
        leap_change_gps_s=leap_gps_s + 1,
    )
    edges = _edge_labels_ok(sim)
    assert len({u for _, u in edges}) == len(edges) - 1  # one repeated POSIX second


def _mark(host_ns: int, utc_ns: int) -> GpsTimeMark:
    return GpsTimeMark(stamp=Stamp(arrival_ns=host_ns), source="nmea:RMC", utc_ns=utc_ns)


def test_gpsd_rule_rejects_edges_without_a_current_fix() -> None:
    tb = Timebase(TimebaseConfig())
    utc0 = utc_datetime_to_ns(dt.datetime(2026, 5, 1, 10, 0, 0, tzinfo=dt.UTC))
    h0 = 10 * NS_PER_S
    assert not tb.pps(PpsEdge(host_ns=h0, sequence=0, source="t"))
    assert tb.stats.pps_rejected == {"no-fix": 1}
    tb.time_mark(_mark(h0 + 200_000_000, utc0), h0 + 200_000_000)
    # The next edge 1.3 s after the fix: too old.
    assert not tb.pps(PpsEdge(host_ns=h0 + 1_500_000_000, sequence=1, source="t"))
    assert tb.stats.pps_rejected["fix-too-old"] == 1
    tb.time_mark(_mark(h0 + 1_700_000_000, utc0 + NS_PER_S), h0 + 1_700_000_000)
    assert tb.pps(PpsEdge(host_ns=h0 + 2_500_000_000, sequence=2, source="t"))
    assert tb.last_edge_utc_ns == utc0 + 2 * NS_PER_S
    # The same second again: rejected.
    assert not tb.pps(PpsEdge(host_ns=h0 + 2_600_000_000, sequence=3, source="t"))


# -- stamps against the lookups as they were before the speed-up --------------------------


def _old_gps(tb: Timebase, host_ns: int) -> tuple[int, TimeQuality, int] | None:
    """Timebase._gps before it kept the config's products."""
    cfg = tb.config
    best: tuple[int, TimeQuality, int] | None = None
    if len(tb._pps.points) >= 2 and tb._last_edge_host is not None:
        since = host_ns - tb._last_edge_host
        sigma = max(tb._pps.sigma_ns(host_ns, floor_ns=1000.0), float(tb._off_by_ns))
        if since <= cfg.lock_timeout_s * 1e9:
            best = (tb._pps.gps(host_ns), TimeQuality.PPS_LOCKED, round(sigma))
        else:
            sigma += cfg.holdover_drift_ppb * 1e-9 * max(0, since)
            best = (tb._pps.gps(host_ns), TimeQuality.PPS_HOLDOVER, round(sigma))
    if tb._nmea.points and (best is None or best[2] > cfg.nmea_sigma_ms * 1e6):
        line = tb._nmea
        gps_ns = line.gps(host_ns) if len(line.points) >= 2 else _offset_only(line, host_ns)
        age = max(0, host_ns - line.points[-1][0])
        sigma = cfg.nmea_sigma_ms * 1e6 + MAX_RATE_ERROR * age
        best = (gps_ns, TimeQuality.NMEA_ONLY, round(sigma))
    return best


def _old_leap_at_gps(tb: Timebase, gps_ns: int) -> int:
    """Timebase.leap_at_gps before it kept the span it found last."""
    if tb.config.leap_seconds is not None:
        return tb.config.leap_seconds
    i = bisect.bisect_right(tb._leaps, (gps_ns, 1 << 30)) - 1
    return tb._leaps[max(i, 0)][1]


def _old_to_utc(tb: Timebase, host_ns: int) -> tuple[int, TimeQuality, int | None] | None:
    found = _old_gps(tb, host_ns)
    if found is None:
        if tb.free_running_offset_ns is None:
            return None
        return host_ns + tb.free_running_offset_ns, TimeQuality.FREE_RUNNING, None
    gps_ns, quality, sigma = found
    return GPS_EPOCH_UTC_NS + gps_ns - _old_leap_at_gps(tb, gps_ns) * NS_PER_S, quality, sigma


@settings(max_examples=60, deadline=None)
@given(
    lock_timeout_s=st.sampled_from([0.3, 2.5, 7.1]),
    holdover_drift_ppb=st.sampled_from([0.0, 1000.0, 333.3]),
    nmea_sigma_ms=st.sampled_from([0.001, 100.0, 0.7]),
    leap_seconds=st.sampled_from([None, None, 18]),
    start=st.sampled_from([(2016, 12, 31, 23, 59), (2026, 12, 31, 23, 59), (2026, 5, 1, 10, 0)]),
    free_running=st.sampled_from([None, 1_700_000_000 * NS_PER_S]),
    seed=st.integers(0, 2**32),
)
def test_stamps_are_what_the_old_lookups_give(
    *,
    lock_timeout_s: float,
    holdover_drift_ppb: float,
    nmea_sigma_ms: float,
    leap_seconds: int | None,
    start: tuple[int, int, int, int, int],
    free_running: int | None,
    seed: int,
) -> None:
    config = TimebaseConfig(
        lock_timeout_s=lock_timeout_s,
        holdover_drift_ppb=holdover_drift_ppb,
        nmea_sigma_ms=nmea_sigma_ms,
        leap_seconds=leap_seconds,
        window=4,
    )
    tb = Timebase(config, free_running)
    rng = random.Random(seed)
    utc = utc_datetime_to_ns(dt.datetime(*start, tzinfo=dt.UTC)) + 40 * NS_PER_S
    host = rng.randrange(10**12, 10**13)
    for _ in range(250):
        utc += NS_PER_S
        host += NS_PER_S + rng.randint(-30_000, 30_000)
        if rng.random() < 0.8:  # the second's PPS edge (sometimes missed, now and then off)
            off = rng.choice([0, 0, 0, rng.randint(-(10**9), 10**9)])
            tb.pps(PpsEdge(host_ns=host + off, sequence=0, source="t"))
        if rng.random() < 0.9:  # its time mark, a leap count stated now and then
            stated = rng.choice([None, None, None, 17, 18, 19])
            mark = GpsTimeMark(Stamp(host), "t", utc - NS_PER_S, leap_seconds=stated)
            tb.time_mark(mark, host + rng.randint(0, 200_000_000))
        if rng.random() < 0.05:
            host += rng.randint(0, 20 * NS_PER_S)  # a gap: holdover, then NMEA only
        for _ in range(3):
            at = host + rng.choice([0, rng.randint(-(2 * NS_PER_S), 3 * NS_PER_S)])
            assert tb.to_utc(at) == _old_to_utc(tb, at)
        # around the starts of the leap schedule's entries, and anywhere
        start_ns = rng.choice(tb._leaps)[0]
        for gps_ns in (start_ns - 1, start_ns, start_ns + 1, rng.randint(-(2**64), 2**64)):
            assert tb.leap_at_gps(gps_ns) == _old_leap_at_gps(tb, gps_ns)


class _LookupOnPublish(Timebase):
    """A Timebase whose leap schedule is looked up the moment it is bound to ``_leaps``.

    That is what the recorder's thread (``to_utc`` when a file opens) may do while the
    pipeline's thread replaces the schedule.  Each bound schedule is noted with what it
    held when bound, to check that none is changed afterwards.
    """

    def __init__(self, config: TimebaseConfig, probe_gps_ns: list[int]) -> None:
        self.published: list[tuple[object, list[tuple[int, int]]]] = []
        self.probe_gps_ns: list[int] = []
        super().__init__(config)
        self.probe_gps_ns = probe_gps_ns

    @property  # type: ignore[override]
    def _leaps(self) -> tuple[tuple[int, int], ...]:
        return self.__dict__["_bound_leaps"]  # type: ignore[no-any-return]

    @_leaps.setter
    def _leaps(self, schedule: tuple[tuple[int, int], ...]) -> None:
        self.__dict__["_bound_leaps"] = schedule
        self.published.append((schedule, list(schedule)))
        for gps_ns in self.probe_gps_ns:
            self.leap_at_gps(gps_ns)


def test_a_lookup_while_the_receiver_states_a_new_leap_count_is_not_kept_stale() -> None:
    # The receiver states GPS-UTC = 19 from 2027-01-01 on (the table says 18); a lookup
    # lands right as the new schedule is bound.  Before the fix the schedule was bound
    # without its new entry, then appended to: the span found (18 until the end of time)
    # stayed cached for that same list, and every later stamp was 1 s off.
    utc = utc_datetime_to_ns(dt.datetime(2027, 1, 1, 0, 0, 30, tzinfo=dt.UTC))
    stated_gps_ns = utc - GPS_EPOCH_UTC_NS + 19 * NS_PER_S
    later = stated_gps_ns + 3600 * NS_PER_S
    before = stated_gps_ns - 3600 * NS_PER_S
    tb = _LookupOnPublish(TimebaseConfig(), probe_gps_ns=[later, before])
    assert tb.leap_at_gps(later) == 18
    tb.time_mark(GpsTimeMark(Stamp(10**12), "t", utc, leap_seconds=19), 10**12)
    assert tb.stats.leap_changes == 1
    assert len(tb.published) == 2  # the table, then the receiver's schedule
    assert tb.leap_at_gps(later) == 19 == _old_leap_at_gps(tb, later)
    assert tb.leap_at_gps(before) == 18 == _old_leap_at_gps(tb, before)
    assert tb.gps_to_utc(later) == utc + 3600 * NS_PER_S
    for schedule, held in tb.published:
        assert list(schedule) == held  # a bound schedule is never changed in place


def test_a_reader_thread_sees_one_fit_or_the_next_never_half() -> None:
    """The recorder's thread maps host times (to_utc) while the pipeline's refits the line:
    every answer it gets must be one some whole fit gives."""
    rng = random.Random(7)
    points = [(i * NS_PER_S + rng.randint(0, 200_000), i * NS_PER_S + 10**15) for i in range(400)]
    probe = 200 * NS_PER_S
    valid = set()
    replica = _Line(deque(maxlen=8))
    for h, g in points:
        replica.add(h, g)
        valid.add(replica.gps(probe))
    line = _Line(deque(maxlen=8))
    line.add(*points[0])
    valid.add(line.gps(probe))
    torn: list[int] = []
    done = threading.Event()

    def read() -> None:
        while not done.is_set():
            value = line.gps(probe)
            if value not in valid:
                torn.append(value)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter allows
    reader = threading.Thread(target=read)
    reader.start()
    try:
        for h, g in points[1:]:
            line.add(h, g)
    finally:
        done.set()
        reader.join()
        sys.setswitchinterval(interval)
    assert torn == []


def test_edges_far_from_the_start_of_their_second_are_refused() -> None:
    # the trailing edges of a 300 ms pulse (the line's polarity set wrong): gpsd's rule
    # labels them, and the line locked 0.3 s off with a microsecond sigma (seen when
    # nmea_delay_ms is near the receiver's; with the default 0, a 0.5 s square wave)
    tb = Timebase(TimebaseConfig(nmea_delay_ms=150.0))
    _feed(tb, range(40), late_s=0.15, edge_s=0.3)
    assert tb.stats.pps_rejected["off-phase"] >= 35  # all once the NMEA line has 4 marks
    found = tb.to_utc(10**12 + 39 * NS_PER_S)
    assert found is not None and found[1] == TimeQuality.NMEA_ONLY  # honest: ~0.1 s


def test_a_square_wave_s_trailing_edges_are_refused_with_the_default_delay() -> None:
    tb = Timebase(TimebaseConfig())
    _feed(tb, range(40), late_s=0.15, edge_s=0.5)
    assert tb.stats.pps_rejected["off-phase"] >= 35
