"""Host monotonic time -> GPS-locked UTC: a line fitted on PPS edges.

The model is kept on the GPS time scale (continuous: no leap seconds), so a
leap second, midnight or a week rollover is just another second.  UTC comes
out at the edge with the leap second count in force (receiver-stated when the
receiver states it, else the built-in table); during an inserted leap second
the POSIX UTC value repeats, as POSIX time does.

Whole seconds come from the receiver's time marks (NMEA ZDA/RMC/GGA, SiRF MID
41/52) with gpsd's rule: a PPS edge is labelled with the second of the last
fix seen before it, plus one, and rejected when that fix is more than 1.1 s
old (protocols.md section 5.5).  Once the line is fitted, edges are labelled
by the line itself (it predicts each edge to microseconds), and the marks
only cross-check it, until they disagree with it by the same whole seconds for
``reacquire_after`` edges in a row: then the line was labelled wrong at its
start (messages more than a second late then, a cold receiver's default leap
count) and is relabelled whole (``relabels``).  Off-line edges (a host clock
step) widen the stated sigma by how far off they were until an edge fits again.
Edges the marks place mid-second (a trailing edge: the line's polarity wrong) are
refused as ``off-phase``.

Time qualities, best first: PPS_LOCKED (an edge accepted within
``lock_timeout_s``), PPS_HOLDOVER (extrapolated, sigma growing at
``holdover_drift_ppb``), NMEA_ONLY (a line fitted on the arrival of the
receiver's first time message of each second, with ``nmea_sigma_ms``
stated, growing by ``MAX_RATE_ERROR`` per second since the last mark),
FREE_RUNNING (host clock + an offset known at start), NONE.
Whichever of PPS holdover and NMEA-only has the smaller sigma is used.

Pure and deterministic: time only comes in through the arguments.
"""

from __future__ import annotations

import bisect
import datetime as dt
import math
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

from drivers.gpstime import GPS_EPOCH_UTC_NS, NS_PER_S, WEEK_NS, leap_seconds_at_utc
from drivers.records import ClockState, GpsTimeMark, PpsEdge, TimeQuality
from drivers.tables import limited

MARK_REPEAT_S = 2  # a mark up to this many seconds before the last is a repeat (dropped)
# an edge the NMEA line puts further than this from its second's start is not its edge
# (the line is biased by as much as nmea_delay_ms is off: 0.45 s leaves it 0-0.6 s)
PHASE_LIMIT_S = 0.45
OFF_SECOND_S = 0.2  # ... and one this far from any whole second is not on a second
PHASE_MARKS_NS = 8 * NS_PER_S  # the marks the phase is taken from: the last 8 s
MAX_RATE_ERROR = 500e-6  # a host clock is never off by more than this (crystal + NTP slew)
NMEA_STEP_SIGMAS = 5.0  # a time mark this many nmea_sigma off the NMEA line is held out

LeapSchedule = tuple[tuple[int, int], ...]  # (GPS ns from which it holds, GPS-UTC), by start


@dataclass(frozen=True, slots=True)
class TimebaseConfig:
    """The ``[timebase]`` table."""

    # true PPS edge -> its host stamp (subtracted)
    pps_latency_us: float = limited(0.0, low=-1e6, high=1e6)
    # gpsd: no current GPS seconds when the last fix is older
    max_fix_age_s: float = limited(1.1, low=0.01, high=60.0)
    window: int = limited(32, low=2, high=3600)  # PPS edges (or NMEA seconds) in the line fit
    # PPS_LOCKED while the last accepted edge is younger
    lock_timeout_s: float = limited(2.5, low=0.01, high=3600.0)
    # assumed host oscillator wander once PPS is lost
    holdover_drift_ppb: float = limited(1000.0, low=0.0, high=1e6)
    # an edge further than this (or 6 sigma) off the line: rejected
    pps_tolerance_us: float = limited(200.0, low=0.001, high=1e6)
    # consecutive off-line edges before the line is dropped
    reacquire_after: int = limited(5, low=1, high=3600)
    # top of the second -> first byte of the receiver's first time message
    nmea_delay_ms: float = limited(0.0, low=-1000.0, high=1000.0)
    nmea_sigma_ms: float = limited(100.0, low=0.001, high=1e4)  # stated 1-sigma of NMEA-only time
    # override GPS-UTC; else receiver-stated, else table
    leap_seconds: int | None = limited(None, low=0, high=100)


class _Fit(NamedTuple):
    """gps = g0 + slope * (host - h0), with what the line's sigma needs."""

    h0: int
    g0: int
    slope: float
    mean_x: float
    sxx: float
    rms_ns: float
    n: int


_NO_FIT = _Fit(0, 0, 1.0, 0.0, 0.0, 0.0, 0)


@dataclass(slots=True)
class _Line:
    """Least-squares line gps = g0 + slope * (host - h0) over a window of points.

    The fit is published as one immutable tuple: the recorder's thread reads the line
    (``to_utc``, when a file opens) while the pipeline's thread refits it, and must see
    the old fit or the new one, never half of each."""

    points: deque[tuple[int, int]]
    fit: _Fit = _NO_FIT

    def add(self, host_ns: int, gps_ns: int) -> None:
        self.points.append((host_ns, gps_ns))
        self._fit()

    def shift(self, gps_ns: int) -> None:
        """Every point's GPS time moved by ``gps_ns`` (whole seconds relabelled)."""
        moved = [(h, g + gps_ns) for h, g in self.points]
        self.points.clear()
        self.points.extend(moved)
        self._fit()

    def _fit(self) -> None:
        pts = self.points
        h0, g0 = pts[-1]
        n = len(pts)
        xs = [float(h - h0) for h, _ in pts]
        ys = [float(g - g0) for _, g in pts]
        mx, my = sum(xs) / n, sum(ys) / n
        sxx = sum((x - mx) ** 2 for x in xs)
        if n >= 2 and sxx > 0:
            slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sxx
        else:
            slope = 1.0
        # The offset through the centroid, re-expressed at the newest point.
        offset = my - slope * mx
        res = [y - offset - slope * x for x, y in zip(xs, ys, strict=True)]
        rms_ns = math.sqrt(sum(r * r for r in res) / max(1, n - 2)) if n > 2 else 0.0
        self.fit = _Fit(h0, g0 + round(offset), slope, mx, sxx, rms_ns, n)

    @property
    def slope(self) -> float:
        return self.fit.slope

    def gps(self, host_ns: int) -> int:
        f = self.fit
        return f.g0 + round((host_ns - f.h0) * f.slope)

    def sigma_ns(self, host_ns: int, floor_ns: float) -> float:
        """1-sigma of the line at host_ns (fit residuals, floored)."""
        f = self.fit
        s = max(f.rms_ns, floor_ns)
        x = float(host_ns - f.h0)
        lever = (x - f.mean_x) ** 2 / f.sxx if f.sxx > 0 else 0.0
        return s * math.sqrt(1.0 / f.n + lever)


@dataclass(slots=True)
class TimebaseStats:
    pps_edges: int = 0
    pps_accepted: int = 0
    pps_rejected: dict[str, int] = field(default_factory=dict)
    marks: int = 0
    marks_disagreeing: int = 0  # mark-derived label != line label (counted, line wins)
    relabels: int = 0  # the line relabelled: the marks disagreed alike for reacquire_after
    reacquisitions: int = 0
    leap_changes: int = 0
    nmea_outliers: int = 0  # marks held out of the NMEA line (a late read)
    nmea_restarts: int = 0  # two held out in a row: the host clock stepped, the line restarted

    def reject(self, reason: str) -> None:
        self.pps_rejected[reason] = self.pps_rejected.get(reason, 0) + 1


class Timebase:
    """The clock model.  Feed it PPS edges and time marks; ask it for UTC of host times."""

    def __init__(self, config: TimebaseConfig, free_running_offset_ns: int | None = None) -> None:
        self.config = config
        self.free_running_offset_ns = free_running_offset_ns  # UTC - monotonic at start
        self.stats = TimebaseStats()
        self._pps = _Line(deque(maxlen=config.window))
        self._nmea = _Line(deque(maxlen=config.window))
        self._last_edge_host: int | None = None
        self._last_label_s: int | None = None
        self._off_line = 0
        self._off_by_ns = 0  # how far the off-line edges since the last fitting one were
        self._disagreeing = (0, 0)  # (seconds the marks say more than the line, edges)
        self._off_phase_run = 0  # off-phase edges in a row
        self._nmea_held: tuple[int, int] | None = None  # the last mark held out of the line
        # Recent marks as (host_ns of first arrival, gps second): the latch of gpsd.
        self._marks: deque[tuple[int, int, int]] = deque(maxlen=8)  # (host, gps_s, frac_ns)
        self._last_mark_s: int | None = None
        # Leap schedule on the GPS scale: (gps_ns from which it holds, GPS-UTC).  A tuple,
        # replaced whole and never changed in place: the recorder's thread reads it
        # (to_utc) while the pipeline's thread may replace it, and _leap_span is keyed
        # on its identity.
        self._leaps: LeapSchedule = _table_schedule()
        # The entry of _leaps found last, as (schedule, from, until, GPS-UTC): stamps come
        # in time order, so the next one almost always falls in the same span (~100 ns
        # a lookup instead of ~270 for the bisection).  The span holds for the schedule
        # it names, which cannot change; a replaced schedule is simply a miss.
        self._leap_span: tuple[LeapSchedule, int, int, int] = ((), 0, 0, 0)
        # Config products, worked out once (the same floats and ints the expressions give).
        self._pps_latency_ns = round(config.pps_latency_us * 1e3)
        self._max_fix_age_ns = config.max_fix_age_s * 1e9
        self._lock_timeout_ns = config.lock_timeout_s * 1e9
        self._holdover_per_ns = config.holdover_drift_ppb * 1e-9
        self._pps_tolerance_ns = config.pps_tolerance_us * 1e3
        self._nmea_delay_ns = round(config.nmea_delay_ms * 1e6)
        self._nmea_sigma_ns = config.nmea_sigma_ms * 1e6
        self._nmea_step_ns = NMEA_STEP_SIGMAS * config.nmea_sigma_ms * 1e6

    # -- inputs --------------------------------------------------------------

    def time_mark(self, mark: GpsTimeMark, host_ns: int) -> None:
        """A receiver's statement of time; ``host_ns`` = first byte of its message."""
        self.stats.marks += 1
        if mark.leap_seconds is not None and self.config.leap_seconds is None:
            self._note_stated_leap(mark)
        gps_ns = self._mark_gps_ns(mark)
        sec, frac = divmod(gps_ns, NS_PER_S)
        last = self._last_mark_s
        if last is not None and last - MARK_REPEAT_S <= sec <= last:
            return  # the same second again (GGA after RMC): gpsd latches only the first
        # A mark far behind the last one is taken as new: that last one was wrong (a date
        # corrupted past its checksum, a receiver restarting ahead), and keeping it as the
        # latch would drop every mark until true time passed it.
        self._last_mark_s = sec
        self._marks.append((host_ns, sec, frac))
        if frac == 0 or mark.pps_aligned:
            # A whole-second epoch time: its message started nmea_delay after that second.
            self._nmea_add(host_ns, sec * NS_PER_S + self._nmea_delay_ns)

    def _nmea_add(self, host_ns: int, gps_ns: int) -> None:
        """A whole-second mark into the NMEA line, unless it is far off the line.

        One far-off mark is a late read: held out.  Two in a row mean the host
        clock stepped (a VM pause, a suspend): the line restarts from them, so
        stamps are right again at once instead of after a whole window.
        """
        line = self._nmea
        if len(line.points) >= 2 and abs(line.gps(host_ns) - gps_ns) > self._nmea_step_ns:
            held, self._nmea_held = self._nmea_held, (host_ns, gps_ns)
            if held is None:
                self.stats.nmea_outliers += 1
                return
            self.stats.nmea_restarts += 1
            line.points.clear()
            line.add(*held)
        self._nmea_held = None
        line.add(host_ns, gps_ns)

    def pps(self, edge: PpsEdge) -> bool:
        """One PPS assert edge; True when it was accepted into the line."""
        self.stats.pps_edges += 1
        h = edge.host_ns - self._pps_latency_ns
        if self._last_edge_host is not None and h <= self._last_edge_host:
            self.stats.reject("not-after-previous")
            return False
        label = self._label(h)
        if label is None:
            return False
        if self._last_label_s is not None and label <= self._last_label_s:
            self.stats.reject("second-already-used")
            return False
        if self._off_phase(h, label):
            return False
        self._pps.add(h, label * NS_PER_S)
        self._last_edge_host = h
        self._last_label_s = label
        self.stats.pps_accepted += 1
        return True

    # -- outputs -------------------------------------------------------------

    @property
    def last_edge_gps_s(self) -> int | None:
        """The whole GPS second the last accepted edge was labelled with."""
        return self._last_label_s

    @property
    def last_edge_utc_ns(self) -> int | None:
        """UTC of the whole second the last accepted edge was labelled with."""
        if self._last_label_s is None:
            return None
        return self.gps_to_utc(self._last_label_s * NS_PER_S)

    def to_utc(self, host_ns: int) -> tuple[int, TimeQuality, int | None] | None:
        """(UTC ns, quality, 1-sigma ns) of a host monotonic instant, or None before any time."""
        found = self._gps(host_ns)
        if found is None:
            if self.free_running_offset_ns is None:
                return None
            return host_ns + self.free_running_offset_ns, TimeQuality.FREE_RUNNING, None
        gps_ns, quality, sigma = found
        return self.gps_to_utc(gps_ns), quality, sigma

    def quality(self, host_ns: int) -> TimeQuality:
        found = self.to_utc(host_ns)
        return TimeQuality.NONE if found is None else found[1]

    def gps_to_utc(self, gps_ns: int) -> int:
        return GPS_EPOCH_UTC_NS + gps_ns - self.leap_at_gps(gps_ns) * NS_PER_S

    def utc_to_gps(self, utc_ns: int) -> int:
        """UTC (POSIX) -> GPS ns; in a repeated POSIX second the later meaning is taken."""
        guess = utc_ns - GPS_EPOCH_UTC_NS
        if self.config.leap_seconds is not None:
            return guess + self.config.leap_seconds * NS_PER_S
        for start, value in reversed(self._leaps):
            if guess + value * NS_PER_S >= start:
                return guess + value * NS_PER_S
        return guess

    def leap_at_gps(self, gps_ns: int) -> int:
        if self.config.leap_seconds is not None:
            return self.config.leap_seconds
        leaps = self._leaps  # read once: all below comes from this one (unchangeable) schedule
        schedule, since, until, leap = self._leap_span
        if schedule is leaps and since <= gps_ns < until:
            return leap
        i = max(bisect.bisect_right(leaps, (gps_ns, 1 << 30)) - 1, 0)
        # entry i holds from its start (the first one also before it) until the next's
        since = leaps[i][0] if i else -(2**63)
        until = leaps[i + 1][0] if i + 1 < len(leaps) else 2**63
        self._leap_span = (leaps, since, until, leaps[i][1])
        return leaps[i][1]

    def state(self, host_ns: int) -> ClockState:
        """The model as a ClockState record (for the recorder and status)."""
        found = self._gps(host_ns)
        if found is None:
            offset = self.free_running_offset_ns
            quality = TimeQuality.NONE if offset is None else TimeQuality.FREE_RUNNING
            epoch_utc = host_ns + (offset or 0)
            rate_ppb, sigma = 0.0, None
            leap = self.leap_at_gps(self.utc_to_gps(epoch_utc))
        else:
            gps_ns, quality, sigma = found
            line = self._pps if quality >= TimeQuality.PPS_HOLDOVER else self._nmea
            rate_ppb = (line.slope - 1.0) * 1e9
            epoch_utc = self.gps_to_utc(gps_ns)
            leap = self.leap_at_gps(gps_ns)
        return ClockState(
            host_ns=host_ns,
            epoch_host_ns=host_ns,
            epoch_utc_ns=epoch_utc,
            rate_ppb=rate_ppb,
            quality=quality,
            sigma_ns=sigma,
            pps_edges=self.stats.pps_accepted,
            pps_rejected=sum(self.stats.pps_rejected.values()),
            last_pps_host_ns=self._last_edge_host,
            leap_seconds=leap,
        )

    def as_dict(self, host_ns: int) -> dict[str, object]:
        state = self.state(host_ns)
        return {
            "quality": state.quality.name,
            "sigma_ns": state.sigma_ns,
            "rate_ppb": round(state.rate_ppb, 1),
            "leap_seconds": state.leap_seconds,
            "pps_edges": self.stats.pps_edges,
            "pps_accepted": self.stats.pps_accepted,
            "pps_rejected": dict(self.stats.pps_rejected),
            "pps_age_s": None
            if self._last_edge_host is None
            else round((host_ns - self._last_edge_host) / 1e9, 3),
            "time_marks": self.stats.marks,
            "marks_disagreeing": self.stats.marks_disagreeing,
            "relabels": self.stats.relabels,
            "reacquisitions": self.stats.reacquisitions,
            "nmea_outliers": self.stats.nmea_outliers,
            "nmea_restarts": self.stats.nmea_restarts,
        }

    # -- internals -----------------------------------------------------------

    def _gps(self, host_ns: int) -> tuple[int, TimeQuality, int] | None:
        best: tuple[int, TimeQuality, int] | None = None
        pps = self._pps
        if len(pps.points) >= 2 and self._last_edge_host is not None:
            since = host_ns - self._last_edge_host
            # off-line edges since the last fitting one: the host clock may have stepped
            sigma = max(pps.sigma_ns(host_ns, floor_ns=1000.0), float(self._off_by_ns))
            if since <= self._lock_timeout_ns:
                best = (pps.gps(host_ns), TimeQuality.PPS_LOCKED, round(sigma))
            else:
                sigma += self._holdover_per_ns * max(0, since)
                best = (pps.gps(host_ns), TimeQuality.PPS_HOLDOVER, round(sigma))
        line = self._nmea
        if line.points and (best is None or best[2] > self._nmea_sigma_ns):
            gps_ns = line.gps(host_ns) if len(line.points) >= 2 else _offset_only(line, host_ns)
            # without new marks the line is extrapolated: a host clock off by up to
            # MAX_RATE_ERROR moves it that much per second of age
            age = max(0, host_ns - line.points[-1][0])
            sigma = self._nmea_sigma_ns + MAX_RATE_ERROR * age
            best = (gps_ns, TimeQuality.NMEA_ONLY, round(sigma))
        return best

    def _label(self, h: int) -> int | None:
        """The whole GPS second of an edge at host time h, or None (rejected, counted)."""
        from_fix, why_not = self._fix_label(h)
        line = self._pps
        if len(line.points) >= 2 and self._last_edge_host is not None:
            predicted = line.gps(h)
            sec = (predicted + NS_PER_S // 2) // NS_PER_S
            off = abs(predicted - sec * NS_PER_S)
            since = max(0, h - self._last_edge_host)
            sigma = line.sigma_ns(h, 1000.0) + self._holdover_per_ns * since
            tolerance = max(self._pps_tolerance_ns, 6 * sigma)
            if off <= tolerance:
                self._off_line = 0
                self._off_by_ns = 0
                return self._agreed_label(int(sec), from_fix)
            self.stats.reject("off-line")
            self._off_line += 1
            self._off_by_ns = max(self._off_by_ns, off)  # widens sigma until an edge fits
            if self._off_line < self.config.reacquire_after:
                return None
            # The line no longer describes the edges (host clock stepped? wrong start?).
            self.stats.reacquisitions += 1
            self._off_line = 0
            line.points.clear()
            self._last_edge_host = None
            self._last_label_s = None
        if from_fix is None:
            self.stats.reject(why_not)
            return None
        if len(line.points) == 1:
            # A second edge must sit a whole number of seconds after the first.
            h1, g1 = line.points[0]
            elapsed = (h - h1) / 1e9
            whole = from_fix - g1 // NS_PER_S
            if whole <= 0:
                self.stats.reject("second-already-used")
                return None
            if abs(elapsed - whole) > max(0.002, elapsed * MAX_RATE_ERROR):
                self.stats.reject("inconsistent-start")
                line.points.clear()
                self._last_edge_host = None
                self._last_label_s = None
        return from_fix

    def _off_phase(self, h: int, label: int) -> bool:
        """An edge the receiver's messages place far from the start of its second: a
        trailing edge (the line's polarity wrong: ``dcd`` for ``dcd-low``), or a pulse
        the receiver does not send on the second.  gpsd's labelling cannot see it, and a
        line fitted on such edges is off by the pulse width with a microsecond sigma.

        The messages' estimate of the edge's time is taken from the least delayed of the
        whole-second marks of the last 8 s (a late read only makes its mark look earlier
        in the second; over 8 s the host rate moves it by 4 ms at most).  Counted as
        ``off-phase``; ``reacquire_after`` such edges in a row drop the PPS line fitted
        before them.
        """
        recent = [g + (h - mh) for mh, g in self._nmea.points if 0 <= h - mh <= PHASE_MARKS_NS]
        if not recent:
            return False
        # an edge on its second sits within the messages' delay error of its label; one
        # whole seconds off, but on a second, is a wrong label (relabelled by
        # _agreed_label), not a wrong edge
        offset = max(recent) - label * NS_PER_S
        off_second = (offset + NS_PER_S // 2) % NS_PER_S - NS_PER_S // 2
        if abs(offset) <= PHASE_LIMIT_S * NS_PER_S or abs(off_second) <= OFF_SECOND_S * NS_PER_S:
            self._off_phase_run = 0
            return False
        self.stats.reject("off-phase")
        self._off_phase_run += 1
        if self._off_phase_run >= self.config.reacquire_after:
            self._pps.points.clear()
            self._last_edge_host = None
            self._last_label_s = None
        return True

    def _agreed_label(self, sec: int, from_fix: int | None) -> int:
        """The line's label of an edge, unless the receiver's messages have said another
        second, by the same amount, for ``reacquire_after`` edges in a row: then the line
        was labelled wrong at its start (messages more than a second late then, or a cold
        receiver's default leap count) and is relabelled whole, as gpsd labels every edge
        from the current fix."""
        if from_fix is None or from_fix == sec:
            self._disagreeing = (0, 0)
            return sec
        self.stats.marks_disagreeing += 1
        delta = from_fix - sec
        run = self._disagreeing[1] + 1 if self._disagreeing[0] == delta else 1
        self._disagreeing = (delta, run)
        if run < self.config.reacquire_after:
            return sec
        self.stats.relabels += 1
        self._disagreeing = (0, 0)
        self._pps.shift(delta * NS_PER_S)
        if self._last_label_s is not None:
            self._last_label_s += delta
        return from_fix

    def _fix_label(self, h: int) -> tuple[int | None, str]:
        """gpsd's rule: the second of the last fix before the edge, plus one."""
        last = None
        for mark in self._marks:
            if mark[0] <= h:
                last = mark
        if last is None:
            return None, "no-fix"
        host, sec, frac = last
        if h - host > self._max_fix_age_ns:
            return None, "fix-too-old"
        return sec + (2 if frac > 0.9 * NS_PER_S else 1), ""

    def _mark_gps_ns(self, mark: GpsTimeMark) -> int:
        if mark.gps_week is not None and mark.gps_tow_s is not None:
            return mark.gps_week * WEEK_NS + round(mark.gps_tow_s * NS_PER_S)
        if mark.leap_seconds is not None:
            return mark.utc_ns - GPS_EPOCH_UTC_NS + mark.leap_seconds * NS_PER_S
        return self.utc_to_gps(mark.utc_ns)

    def _note_stated_leap(self, mark: GpsTimeMark) -> None:
        assert mark.leap_seconds is not None
        if mark.gps_week is not None and mark.gps_tow_s is not None:
            gps_ns = mark.gps_week * WEEK_NS + round(mark.gps_tow_s * NS_PER_S)
        else:
            gps_ns = mark.utc_ns - GPS_EPOCH_UTC_NS + mark.leap_seconds * NS_PER_S
        if self.leap_at_gps(gps_ns) == mark.leap_seconds:
            return
        # The receiver knows better than the table: its count holds from this second on.
        self.stats.leap_changes += 1
        start = gps_ns - gps_ns % NS_PER_S
        kept = [entry for entry in self._leaps if entry[0] < start]
        self._leaps = (*kept, (start, mark.leap_seconds))  # published whole, in one step


def _table_schedule() -> LeapSchedule:
    """The built-in leap second table as (GPS ns from which it holds, GPS-UTC)."""
    schedule = [(-(2**62), 0)]
    for year in range(1980, dt.datetime.now(dt.UTC).year + 2):
        for month in (1, 7):
            utc_ns = int(dt.datetime(year, month, 1, tzinfo=dt.UTC).timestamp()) * NS_PER_S
            leap = leap_seconds_at_utc(utc_ns)
            if leap != schedule[-1][1]:
                schedule.append((utc_ns - GPS_EPOCH_UTC_NS + leap * NS_PER_S, leap))
    return tuple(schedule)


def _offset_only(line: _Line, host_ns: int) -> int:
    h, g = line.points[-1]
    return g + (host_ns - h)
