"""NMEA sentences -> records: GpsFix per receiver cycle, GpsTimeMark, SatelliteView.

The framer has already enforced the checksum.  Fields are read by position
from the layouts in :mod:`drivers.nmea.spec` (pynmea2's field names, checked
against pynmea2 in the tests) and converted strictly: what does not convert,
or is out of range, is ``None`` and counted in :attr:`NmeaDecoder.stats`
(pynmea2 itself returns the raw string, or 0.0 for an empty latitude).
:func:`to_pynmea2` gives the pynmea2 object of any frame, for callers who
want it; building one per sentence on the hot path cost more than the whole
decode (see ``bench/bench_decode.py``).

The epoch assembler merges the sentences of one receiver cycle (same UTC
time of day; GSA/GSV/VTG carry no time and join the open cycle) into one
:class:`GpsFix`, like gpsd's TPV.  A cycle is emitted when the next one
starts, or as soon as the sentence that ended the last two cycles arrives.

Time and date follow gpsd, so that fixes agree with gpsd's on its captures:

* a date comes only from RMC with status ``A`` (moved by whole 10-bit week
  rollovers to the one nearest ``reference_date``) and from ZDA; it is carried
  to later cycles and advanced by a day when the time of day wraps past
  midnight (GGA at 00:00:00 after RMC at 23:59:59);
* a time of day is trusted from GGA, GLL, ZDA and RMC ``A``, not from RMC
  ``V`` (receivers send their unset clock there);
* a cycle's time is the first trusted time of day it gets, dated with the
  date in force at that moment; without a known date it is ``None``.
"""

from __future__ import annotations

import datetime as dt
import functools
import math
from collections import Counter
from collections.abc import Callable

import pynmea2

from drivers.base import Frame
from drivers.gpstime import NS_PER_S
from drivers.nmea.options import DEFAULT_REFERENCE_DATE
from drivers.nmea.spec import (
    GSA_PRN_SLOTS,
    GSV_SATS_PER_SENTENCE,
    KMH_TO_MPS,
    KNOTS_TO_MPS,
    index,
)
from drivers.records import (
    FixMode,
    GpsFix,
    GpsTimeMark,
    Record,
    SatelliteInfo,
    SatelliteView,
    Stamp,
)

DAY_NS = 86_400 * NS_PER_S
_FIELDS_AT = len("$GPGGA,")  # decoded sentences have a 2-letter talker + 3-letter type
_COMMA = ord(",")
_HALF_DAY_NS = DAY_NS // 2
_EPOCH_ORDINAL = dt.date(1970, 1, 1).toordinal()
_ENDER_CONFIRMATIONS = 2
_ROLLOVER_DAYS = 1024 * 7
_RAD = math.pi / 180
_isfinite, _cos, _sin = math.isfinite, math.cos, math.sin
_TIME_SOURCES = {kind: f"nmea:{kind}" for kind in ("GGA", "RMC", "GLL", "ZDA")}
_FIX_SENTENCES = frozenset(
    {"GGA", "RMC", "GLL", "GSA"}
)  # cycles that must end with the same sentence before we trust it


def to_pynmea2(frame: Frame) -> pynmea2.NMEASentence:
    """The pynmea2 sentence object of a (checksum-valid) frame; raises pynmea2.ParseError."""
    return pynmea2.parse(frame.data.decode("ascii"), check=True)


# --- strict field conversions: None for empty or invalid -------------------------------


def to_float(text: str) -> float | None:
    if not text:
        return None
    try:
        value = float(text)
    except ValueError:
        return None
    return value if _isfinite(value) else None


def to_int(text: str) -> int | None:
    return int(text) if text.isdigit() else None  # "".isdigit() is False


def time_of_day_ns(text: str) -> int | None:
    """``hhmmss[.sss]`` -> ns since midnight."""
    if len(text) < 6 or not text[:6].isdigit():
        return None
    hhmmss = int(text[:6])
    hh, mm, ss = hhmmss // 10_000, hhmmss // 100 % 100, hhmmss % 100
    if hh > 23 or mm > 59 or ss > 60:
        return None
    frac_ns = 0
    if len(text) > 6:
        if text[6] != "." or not (text[7:].isdigit() or text[7:] == ""):
            return None
        digits = text[7:16]
        frac_ns = int(digits) * 10 ** (9 - len(digits)) if digits else 0
    return ((hh * 60 + mm) * 60 + ss) * NS_PER_S + frac_ns


def date_ddmmyy(text: str) -> dt.date | None:
    if len(text) != 6 or not text.isdigit():
        return None
    yy = int(text[4:6])
    year = 1900 + yy if yy >= 80 else 2000 + yy  # NMEA's two-digit year: 1980..2079
    try:
        return dt.date(year, int(text[2:4]), int(text[0:2]))
    except ValueError:
        return None


def nearest_rollover(date: dt.date, reference: dt.date) -> dt.date:
    """RMC's date moved by whole 1024-week GPS rollovers to the one nearest ``reference``.

    Receivers with the 10-bit week bug send dates 19.6 years in the past
    (a 2002 date in 2022); the two-digit year cannot tell.  Dates within
    9.8 years of the reference are unchanged.  ZDA's four-digit year is
    taken as sent.
    """
    days = (reference - date).days
    shifts = round(days / _ROLLOVER_DAYS)
    return date + dt.timedelta(days=shifts * _ROLLOVER_DAYS) if shifts else date


def angle_deg(value: str, hemisphere: str, negative: str, max_deg: float) -> float | None:
    """``(d)ddmm.mmmm`` + hemisphere letter -> signed degrees."""
    if hemisphere not in ("N", "S", "E", "W"):
        return None
    number = to_float(value)
    if number is None or number < 0:
        return None
    degrees = int(number // 100)
    minutes = number - degrees * 100
    if minutes >= 60.0:
        return None
    deg = degrees + minutes / 60.0
    if deg > max_deg:
        return None
    return -deg if hemisphere == negative else deg


@functools.lru_cache(maxsize=64)
def _fix_source(kinds: tuple[str, ...]) -> str:
    """``("GGA", "GSA", "RMC", "GSA")`` -> ``"nmea:GGA+GSA+RMC"`` (a cycle's kinds recur)."""
    return "nmea:" + "+".join(sorted(set(kinds)))


def _date_ns(date: dt.date) -> int:
    return (date.toordinal() - _EPOCH_ORDINAL) * DAY_NS


# --- the cycle being assembled ---------------------------------------------------------


class _Epoch:
    """Scratch state of one cycle.  A plain class: what a cycle does not set reads the
    class default, so opening a cycle (once per second per receiver) sets two attributes."""

    time_ns: int | None = None  # trusted, dated UTC of the cycle
    mode: FixMode | None = None  # what the cycle's sentences said, the last one winning
    lat_deg: float | None = None
    lon_deg: float | None = None
    position_text: tuple[str, ...] = ()  # lat, N/S, lon, E/W as sent (GLL's late time)
    alt_m: float | None = None
    speed_mps: float | None = None
    track_deg: float | None = None
    num_sats: int | None = None
    hdop: float | None = None
    pdop: float | None = None
    last_arrival_ns: int = 0

    def __init__(self, tod_ns: int | None) -> None:
        self.tod_ns = tod_ns  # time of day that identifies the cycle (from any timed sentence)
        self.kinds: list[str] = []

    def fix(self, stamp: Stamp) -> GpsFix:
        mode = FixMode.NO_FIX if self.mode is None else self.mode
        source = _fix_source(tuple(self.kinds))
        if mode == FixMode.NO_FIX:
            return GpsFix(
                stamp, source, self.time_ns, mode,
                num_sats=self.num_sats, hdop=self.hdop, pdop=self.pdop,
            )  # fmt: skip
        speed, track, lat, lon = self.speed_mps, self.track_deg, self.lat_deg, self.lon_deg
        vel_n = vel_e = None
        if track is not None:
            track *= _RAD
            if speed is not None:
                vel_n, vel_e = speed * _cos(track), speed * _sin(track)
        return GpsFix(
            stamp,
            source,
            self.time_ns,
            mode,
            lat_rad=None if lat is None else lat * _RAD,
            lon_rad=None if lon is None else lon * _RAD,
            alt_m=self.alt_m if mode == FixMode.FIX_3D else None,
            speed_mps=speed,
            track_rad=track,
            vel_n=vel_n,
            vel_e=vel_e,
            num_sats=self.num_sats,
            hdop=self.hdop,
            pdop=self.pdop,
        )


class NmeaDecoder:
    """Stateful: carries the date, the open cycle and the GSV parts between sentences."""

    def __init__(self, reference_date: str = DEFAULT_REFERENCE_DATE) -> None:
        self.stats: Counter[str] = Counter()
        self._reference = dt.date.fromisoformat(reference_date)
        self._last_mode = FixMode.NO_FIX  # of the last fix emitted
        self._last_had_alt = False  # ... and whether it had an altitude
        self._last_cycle: tuple[int | None, tuple[str, ...]] = (None, ())  # its time, position
        self._sats_used = 0  # PRNs of the latest GSAs (kept across cycles, as gpsd does)
        self._date: dt.date | None = None
        self._last_tod_ns: int | None = None
        self._epoch: _Epoch | None = None
        self._ender: str | None = None  # sentence type that ends a cycle, once learned
        self._ender_votes: tuple[str | None, int] = (None, 0)
        self._gsv_parts: dict[str, list[SatelliteInfo]] = {}  # talker -> satellites so far
        self._gsv_next: dict[str, int] = {}  # talker -> the GSV number expected next
        # PRN fields of the last cycle's GSAs (one per constellation in NMEA 4.x), by system
        # ID ("" where a GN talker without the 4.11 field leaves the system open); converted
        # to sets when a GSV needs them
        self._gsa_prns: dict[str, list[str]] | None = None
        self._gsa_epoch: _Epoch | None = None
        self._used_prns: dict[str, frozenset[int]] = {}
        self._position_text: list[str] = []  # lat, N/S, lon, E/W of the last position
        self._position_value: tuple[float, float] | None = None
        self._last_stamp = Stamp(arrival_ns=0)
        self._midnight_of, self._midnight_ns = dt.date.min, 0  # a date and its 00:00 UTC in ns
        self._rmc_date_text, self._rmc_date_value = "", date_ddmmyy("")
        self._tod_text, self._tod_value = "", time_of_day_ns("")
        self._handlers: dict[str, Callable[[list[str], Frame, list[Record]], None]] = {
            "GGA": self._gga,
            "RMC": self._rmc,
            "GSA": self._gsa,
            "GSV": self._gsv,
            "VTG": self._vtg,
            "ZDA": self._zda,
            "GLL": self._gll,
        }

    # -- entry points

    def decode(self, frame: Frame) -> list[Record]:
        kind, data = frame.kind, frame.data
        handler = self._handlers.get(kind)
        if handler is None:
            self.stats[f"ignored:{kind}"] += 1
            return []
        if data[_FIELDS_AT - 1] != _COMMA:  # "$GPGGA*hh": no fields at all
            self.stats[f"invalid-field:{kind}.count"] += 1
            return []
        fields = data[_FIELDS_AT:-3].decode("ascii").split(",")
        out: list[Record] = []
        handler(fields, frame, out)
        epoch = self._epoch
        if epoch is not None and kind == self._ender and epoch.kinds[-1] == kind:
            self._emit(out)
        return out

    def flush(self) -> list[Record]:
        """End of input: the open cycle as a fix."""
        out: list[Record] = []
        self._emit(out)
        return out

    # -- cycle bookkeeping

    def _emit(self, out: list[Record]) -> None:
        epoch = self._epoch
        if epoch is not None:
            # a cycle of only ZDA (or VTG, GSV) says nothing about the fix: no GpsFix
            if not _FIX_SENTENCES.isdisjoint(epoch.kinds):
                fix = epoch.fix(self._stamp(epoch.last_arrival_ns))
                self._last_mode, self._last_had_alt = fix.fix_mode, fix.alt_m is not None
                self._last_cycle = (epoch.tod_ns, epoch.position_text)
                out.append(fix)
            self._epoch = None

    def _open(
        self, tod_ns: int | None, frame: Frame, out: list[Record], timed: bool = True
    ) -> _Epoch | None:
        """The cycle a sentence belongs to; a new time of day (even "none") closes the open one.

        Untimed sentences (``timed=False``: GSA, GSV, VTG) join the open cycle.
        """
        epoch = self._epoch
        if timed and (epoch is None or epoch.tod_ns != tod_ns):
            if epoch is not None:
                self._learn_ender(epoch.kinds[-1])
                self._emit(out)
            epoch = self._epoch = _Epoch(tod_ns)
        if epoch is None:
            self.stats[f"outside-cycle:{frame.kind}"] += 1
            return None
        epoch.kinds.append(frame.kind)
        epoch.last_arrival_ns = frame.arrival_ns
        return epoch

    def _learn_ender(self, kind: str) -> None:
        last, votes = self._ender_votes
        votes = votes + 1 if kind == last else 1
        self._ender_votes = (kind, votes)
        self._ender = kind if votes >= _ENDER_CONFIRMATIONS else None

    def _trusted_time(
        self, epoch: _Epoch, tod_ns: int, own_date: dt.date | None, frame: Frame, out: list[Record]
    ) -> None:
        last = self._last_tod_ns
        if self._date is not None and last is not None and tod_ns < last - _HALF_DAY_NS:
            self._date += dt.timedelta(days=1)  # the time of day wrapped past midnight
        self._last_tod_ns = tod_ns
        date = own_date if own_date is not None else self._date
        if epoch.time_ns is None and date is not None:
            if date != self._midnight_of:
                self._midnight_of, self._midnight_ns = date, _date_ns(date)
            epoch.time_ns = self._midnight_ns + tod_ns
            stamp = self._stamp(frame.arrival_ns)
            out.append(GpsTimeMark(stamp, _TIME_SOURCES[frame.kind], epoch.time_ns))
        if own_date is not None:
            self._date = own_date

    def _tod(self, text: str) -> int | None:
        """time_of_day_ns, remembered for the next sentence of the cycle (same text)."""
        if text == self._tod_text:
            return self._tod_value
        value = time_of_day_ns(text)
        self._tod_text, self._tod_value = text, value
        return value

    def _rmc_date(self, text: str) -> dt.date | None:
        """RMC's date, rollover-resolved; remembered, as it is the same all day."""
        if text != self._rmc_date_text:
            date = date_ddmmyy(text)
            if date is not None:
                date = nearest_rollover(date, self._reference)
            self._rmc_date_text, self._rmc_date_value = text, date
        return self._rmc_date_value

    def _stamp(self, arrival_ns: int) -> Stamp:
        """Records of the same chunk share one Stamp (immutable, so the same value)."""
        stamp = self._last_stamp
        if stamp.arrival_ns != arrival_ns:
            stamp = self._last_stamp = Stamp(arrival_ns=arrival_ns)
        return stamp

    def _bad(self, kind: str, what: str) -> None:
        self.stats[f"invalid-field:{kind}.{what}"] += 1

    def _position(self, epoch: _Epoch, f: list[str], i_lat: int, kind: str) -> bool:
        """The sentence's position into the cycle (the last one of a cycle wins, as in gpsd);
        False when it has none."""
        text = f[i_lat : i_lat + 4]
        if text == self._position_text:  # GGA and RMC of a cycle repeat the same position
            value = self._position_value
        else:
            lat = angle_deg(text[0], text[1], "S", 90.0)
            lon = angle_deg(text[2], text[3], "W", 180.0)
            value = None if lat is None or lon is None else (lat, lon)
            self._position_text, self._position_value = text, value
        if value is None:
            self._bad(kind, "position")
            return False
        epoch.lat_deg, epoch.lon_deg = value
        epoch.position_text = tuple(text)
        return True

    # -- sentences

    def _gga(self, f: list[str], frame: Frame, out: list[Record]) -> None:
        if len(f) < _GGA_ALT + 1:
            self._bad("GGA", "count")
            return
        tod = self._tod(f[_GGA_TIME])
        epoch = self._open(tod, frame, out)
        if epoch is None:
            return
        if tod is not None:
            self._trusted_time(epoch, tod, None, frame, out)
        quality = to_int(f[_GGA_QUAL])
        sats = epoch.num_sats = to_int(f[_GGA_SATS])
        hdop = to_float(f[_GGA_HDOP])
        if hdop:  # receivers fill a DOP they have not got with 0.0; no DOP is below 1
            epoch.hdop = hdop
        if not quality or not self._position(epoch, f, _GGA_LAT, "GGA"):
            epoch.mode = FixMode.NO_FIX
            return
        alt = epoch.alt_m = to_float(f[_GGA_ALT])
        # gpsd: an altitude from 4 or more satellites is 3-D; fewer than 3 is no fix at all
        # (a "quality 1" GGA with 0 satellites used is a receiver's stale position)
        used = sats or 0
        if used < 3:
            epoch.mode = FixMode.NO_FIX
        elif alt is not None and used >= 4:
            epoch.mode = FixMode.FIX_3D
        else:
            epoch.mode = FixMode.FIX_2D

    def _rmc(self, f: list[str], frame: Frame, out: list[Record]) -> None:
        if len(f) < _RMC_DATE + 1:
            self._bad("RMC", "count")
            return
        tod = self._tod(f[_RMC_TIME])
        epoch = self._open(tod, frame, out)
        if epoch is None:
            return
        if f[_RMC_STATUS] not in _VALID:
            epoch.mode = FixMode.NO_FIX
            return
        if tod is not None:
            self._trusted_time(epoch, tod, self._rmc_date(f[_RMC_DATE]), frame, out)
        if not self._position(epoch, f, _RMC_LAT, "RMC"):
            epoch.mode = FixMode.NO_FIX
            return
        # RMC states no dimension: gpsd keeps the last fix's 3-D, and takes 3-D from the
        # GSA's satellite count or from an altitude already in the cycle
        three_d = (
            self._last_mode == FixMode.FIX_3D or self._sats_used > 3 or epoch.alt_m is not None
        )
        epoch.mode = FixMode.FIX_3D if three_d else FixMode.FIX_2D
        knots = to_float(f[_RMC_SPEED])
        if knots is not None:
            epoch.speed_mps = knots * KNOTS_TO_MPS
        track = to_float(f[_RMC_TRACK])
        if track is not None:
            epoch.track_deg = track

    def _gll(self, f: list[str], frame: Frame, out: list[Record]) -> None:
        if len(f) < _GLL_STATUS + 1:
            self._bad("GLL", "count")
            return
        tod = self._tod(f[_GLL_TIME])
        if self._late_gll(f, tod, frame):
            return
        epoch = self._open(tod, frame, out)
        if epoch is None:
            return
        if tod is not None:
            self._trusted_time(epoch, tod, None, frame, out)
        not_valid = len(f) > _GLL_MODE and f[_GLL_MODE] == "N"  # NMEA 2.3 mode indicator
        if f[_GLL_STATUS] not in _VALID or not_valid:
            epoch.mode = FixMode.NO_FIX
            return
        if not self._position(epoch, f, _GLL_LAT, "GLL"):
            epoch.mode = FixMode.NO_FIX
            return
        # gpsd: 3-D with an altitude in the cycle or 4+ satellites used; else 2-D, unless
        # the cycle already said 3-D and the last fix had an altitude
        if epoch.alt_m is not None or self._sats_used > 3:
            epoch.mode = FixMode.FIX_3D
        elif epoch.mode != FixMode.FIX_3D or not self._last_had_alt:
            epoch.mode = FixMode.FIX_2D

    def _late_gll(self, f: list[str], tod: int | None, frame: Frame) -> bool:
        """A valid GLL stamped one second after the cycle it follows, with that cycle's
        position, is the same epoch (some receivers stamp GLL with the next second); it
        joins that cycle instead of starting one of its own, as in gpsd's output."""
        if tod is None or f[_GLL_STATUS] not in _VALID:
            return False
        position = tuple(f[_GLL_LAT : _GLL_LAT + 4])
        epoch = self._epoch
        if epoch is not None:
            cycle_tod, cycle_position = epoch.tod_ns, epoch.position_text
        else:
            cycle_tod, cycle_position = self._last_cycle
        if cycle_tod is None or (tod - cycle_tod) % DAY_NS != NS_PER_S:
            return False
        if not cycle_position or position != cycle_position:
            return False
        self.stats["gll-late-time"] += 1
        if epoch is not None:
            epoch.kinds.append(frame.kind)
            epoch.last_arrival_ns = frame.arrival_ns
        return True

    def _zda(self, f: list[str], frame: Frame, out: list[Record]) -> None:
        if len(f) < _ZDA_YEAR + 1:
            self._bad("ZDA", "count")
            return
        tod = self._tod(f[_ZDA_TIME])
        epoch = self._open(tod, frame, out)
        if epoch is None or tod is None:
            return
        day, month, year = to_int(f[_ZDA_DAY]), to_int(f[_ZDA_MONTH]), to_int(f[_ZDA_YEAR])
        date = None
        if day is not None and month is not None and year is not None:
            try:
                date = dt.date(year, month, day)
            except ValueError:
                self._bad("ZDA", "date")
        self._trusted_time(epoch, tod, date, frame, out)

    def _gsa(self, f: list[str], frame: Frame, out: list[Record]) -> None:
        if len(f) < _GSA_PDOP + 2:
            self._bad("GSA", "count")
            return
        epoch = self._open(None, frame, out, timed=False)
        self._gsa_used(f, frame, epoch)
        if epoch is None:
            return
        mode = to_int(f[_GSA_MODE])
        if mode in (1, 2, 3):  # the cycle's mode so far is replaced, as in gpsd
            epoch.mode = FixMode(mode)
        epoch.pdop = to_float(f[_GSA_PDOP]) or None  # 0.0: none (as for HDOP)
        hdop = to_float(f[_GSA_PDOP + 1])
        if hdop:
            epoch.hdop = hdop

    def _vtg(self, f: list[str], frame: Frame, out: list[Record]) -> None:
        if len(f) == _VTG_OLD_FIELDS:  # the pre-2.3 form: track T, track M, knots, km/h
            f = [f[0], "T", f[1], "M", f[2], "N", f[3], "K"]
        if len(f) < _VTG_KMH + 1:
            self._bad("VTG", "count")
            return
        epoch = self._open(None, frame, out, timed=False)
        if epoch is None:
            return
        if len(f) > _VTG_MODE and f[_VTG_MODE] == "N":
            return  # NMEA 2.3 "not valid"
        track = to_float(f[_VTG_TRACK])
        if track is not None:
            epoch.track_deg = track
        knots = to_float(f[_VTG_KNOTS])
        kmh = to_float(f[_VTG_KMH])
        if knots is not None:
            epoch.speed_mps = knots * KNOTS_TO_MPS
        elif kmh is not None:
            epoch.speed_mps = kmh * KMH_TO_MPS

    def _gsv(self, f: list[str], frame: Frame, out: list[Record]) -> None:
        self._open(None, frame, out, timed=False)
        total, number = to_int(f[0]) if f else None, to_int(f[1]) if len(f) > 1 else None
        if total is None or number is None or number < 1 or number > total:
            self._bad("GSV", "count")
            return
        talker = frame.data[1:3].decode("ascii")  # GPGSV and GLGSV groups may interleave
        if number == 1:
            parts: list[SatelliteInfo] = []
            self._gsv_parts[talker] = parts
        else:
            pending = self._gsv_parts.get(talker)
            if pending is None or self._gsv_next.get(talker) != number:
                self.stats["gsv-incomplete"] += 1
                self._gsv_parts.pop(talker, None)
                return
            parts = pending
        groups = len(f) - 3
        if groups % 4 == 1:  # NMEA 4.10 adds a signal ID after the groups
            groups -= 1
        used_prns = self._used(talker)
        f = [*f, "", "", ""]  # a short last group: its missing fields read as empty
        for at in range(3, 3 + min(groups, 4 * GSV_SATS_PER_SENTENCE), 4):
            prn_text, elev_text, az_text, snr_text = f[at : at + 4]
            prn = int(prn_text) if prn_text.isdigit() else None
            if not prn:
                continue
            elev, az, snr = to_float(elev_text), to_float(az_text), to_float(snr_text)
            if elev is not None:
                elev = elev * _RAD if -90.0 <= elev <= 90.0 else None
            if az is not None:
                az = az * _RAD if 0.0 <= az <= 360.0 else None
            used = None if used_prns is None else prn in used_prns
            parts.append(SatelliteInfo(prn, elev, az, snr, used))
        self._gsv_next[talker] = number + 1
        if number == total:
            del self._gsv_parts[talker]
            stamp = self._stamp(frame.arrival_ns)
            out.append(SatelliteView(stamp, f"nmea:{talker}GSV", tuple(parts)))

    def _gsa_used(self, f: list[str], frame: Frame, epoch: _Epoch | None) -> None:
        """Keep a GSA's PRNs: the GSAs of one cycle add up (a multi-GNSS receiver sends one
        per constellation: GPGSA + GLGSA, or several GNGSA), a new cycle starts afresh."""
        if self._gsa_prns is None or epoch is None or epoch is not self._gsa_epoch:
            self._gsa_prns = {}
        self._gsa_epoch = epoch
        system_at = _GSA_PDOP + 3
        system = f[system_at] if len(f) > system_at else ""
        if not system:
            system = _SYSTEM_OF_TALKER.get(frame.data[1:3].decode("ascii"), "")
        prns = f[_GSA_PRN0 : _GSA_PRN0 + GSA_PRN_SLOTS]
        self._gsa_prns.setdefault(system, []).extend(prns)
        self._sats_used = sum(1 for slots in self._gsa_prns.values() for x in slots if x.strip("0"))
        self._used_prns = {}

    def _used(self, talker: str) -> frozenset[int] | None:
        """PRNs the last cycle's GSAs say are used in the fix, for the constellation of a
        GSV talker (GPS and BeiDou PRNs overlap); None before any GSA."""
        by_system = self._gsa_prns
        if by_system is None:
            return None
        system = _SYSTEM_OF_TALKER.get(talker, "")
        used = self._used_prns.get(system)
        if used is None:
            if system:
                fields = by_system.get(system, []) + by_system.get("", [])
            else:  # a talker of no one constellation: every GSA counts
                fields = [x for prns in by_system.values() for x in prns]
            used = frozenset(int(x) for x in fields if x.isdigit() and x.strip("0"))
            self._used_prns[system] = used
        return used


_GGA_TIME = index("GGA", "timestamp")
_GGA_LAT = index("GGA", "lat")
_GGA_QUAL = index("GGA", "gps_qual")
_GGA_SATS = index("GGA", "num_sats")
_GGA_HDOP = index("GGA", "horizontal_dil")
_GGA_ALT = index("GGA", "altitude")
_RMC_TIME = index("RMC", "timestamp")
_RMC_STATUS = index("RMC", "status")
_RMC_LAT = index("RMC", "lat")
_RMC_SPEED = index("RMC", "spd_over_grnd")
_RMC_TRACK = index("RMC", "true_course")
_RMC_DATE = index("RMC", "datestamp")
_GLL_LAT = index("GLL", "lat")
_GLL_TIME = index("GLL", "timestamp")
_GLL_STATUS = index("GLL", "status")
_GLL_MODE = index("GLL", "faa_mode")
_VALID = ("A", "D")  # RMC/GLL status: autonomous or differential fix
_ZDA_TIME = index("ZDA", "timestamp")
_ZDA_DAY = index("ZDA", "day")
_ZDA_MONTH = index("ZDA", "month")
_ZDA_YEAR = index("ZDA", "year")
# NMEA 4.11 GSA system ID (field 18) of each GSV talker
_SYSTEM_OF_TALKER = {"GP": "1", "GL": "2", "GA": "3", "GB": "4", "BD": "4", "GQ": "5", "GI": "6"}
_GSA_MODE = index("GSA", "mode_fix_type")
_GSA_PRN0 = index("GSA", "sv_id01")
_GSA_PDOP = index("GSA", "pdop")
_VTG_TRACK = index("VTG", "true_track")
_VTG_KNOTS = index("VTG", "spd_over_grnd_kts")
_VTG_OLD_FIELDS = 4  # 'x.x,x,x.x,x.x': no unit letters (NMEA before 2.3)
_VTG_KMH = index("VTG", "spd_over_grnd_kmph")
_VTG_MODE = index("VTG", "faa_mode")
