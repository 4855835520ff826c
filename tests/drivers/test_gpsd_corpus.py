"""Every gpsd regression capture decodes, and agrees with gpsd's own ``.chk`` output.

For each ``*.log`` in the corpus (CI has more than the three in shared/):

* NMEA captures: the sentences we accept are exactly, in order, the ones
  gpsd echoes in the ``.chk``; so the sentences we reject are exactly the
  ones gpsd drops (and every input byte is accounted for);
* every fix agrees with a gpsd TPV report of the same receiver cycle: fix
  mode, time (ms, as gpsd prints it), lat/lon to 1e-6 deg, speed, track.
  What we report must be in gpsd's TPV and agree; a field gpsd leaves out
  must be ``None`` in ours (gpsd may know more: it carries values over from
  earlier cycles and derives speed from position changes); where we have no
  time, gpsd's TPV has none either or repeats an earlier one;
* every time gpsd reports is the time of one of our fixes (for SiRF binary,
  at least half: gpsd decodes some messages we do not).

NMEA fixes are matched to the TPV lines gpsd printed after the sentences of
the same cycle (the ``.chk`` interleaves them); SiRF fixes by time.  The SiRF
logs carry no leap-second count and gpsd applies its built-in 18 s, so the
decoder is told the same; SiRF's 10-bit week is resolved against the
capture's ``# Date:``, NMEA RMC dates against our default reference date.
"""

from __future__ import annotations

import functools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from drivers import gps, registry
from drivers.base import Frame
from drivers.gps.capture import capture_date, split_capture
from drivers.jsonout import iso_utc
from drivers.records import GpsFix
from tests.support.shared import gpsd_corpus

LOGS = sorted(gpsd_corpus().glob("*.log"))
GPSD_LEAP_SECONDS = 18


@dataclass
class GpsdOutput:
    accepted: list[bytes] = field(default_factory=list)  # sentences gpsd echoed, in order
    tpvs: list[tuple[int, dict[str, Any]]] = field(default_factory=list)  # (after sentence i, TPV)


def read_chk(path: Path) -> GpsdOutput:
    out = GpsdOutput()
    for line in path.read_bytes().splitlines():
        line = line.strip()
        if line.startswith(b"$"):
            out.accepted.append(b"$" + line.lstrip(b"$"))  # some receivers send "$$GPGGA"
        elif line.startswith(b"{"):
            report = json.loads(line)
            if report.get("class") == "TPV":
                out.tpvs.append((len(out.accepted) - 1, report))
    return out


@dataclass
class Decoded:
    frames: list[Frame]
    rejected: list[tuple[str, bytes]]
    fixes: list[GpsFix]
    stats: dict[str, Any]
    payload: bytes


@functools.cache  # each capture is decoded once per test process
def decode(path: Path) -> Decoded:
    header, payload = split_capture(path.read_bytes())
    framer = registry.make_framer("gps")
    rejected: list[tuple[str, bytes]] = []
    framer._nmea.on_reject = lambda reason, data: rejected.append((reason, data))  # type: ignore[attr-defined]
    frames = framer.feed(payload) + framer.flush()
    options: dict[str, object] = {"leap_seconds": GPSD_LEAP_SECONDS}
    date = capture_date(header)
    if date:
        # as `memsnav decode` does: SiRF's 10-bit weeks and RMC's two-digit years are
        # resolved near the capture's date (bu303b: 2002); gpsd keeps RMC dates as sent
        # (tn204's 2002 stays 2002), which a capture's own date gives as well
        options["reference_date"] = date
    decoder = gps.make_decoder(options)
    fixes: list[GpsFix] = []
    for i, frame in enumerate(frames):
        # the frame index as arrival time: a fix's arrival is its cycle's last sentence
        indexed = Frame(frame.protocol, frame.kind, frame.data, arrival_ns=i)
        fixes += [r for r in decoder.decode(indexed) if isinstance(r, GpsFix)]
    fixes += [r for r in decoder.flush() if isinstance(r, GpsFix)]
    return Decoded(frames, rejected, fixes, framer.stats.as_dict(), payload)


def is_binary(decoded: Decoded) -> bool:
    return any(f.protocol == "sirf" for f in decoded.frames)


NMEA_LOGS = [log for log in LOGS if not is_binary(decode(log))]


def deg(rad: float | None) -> float | None:
    return None if rad is None else math.degrees(rad)


def disagreement(fix: GpsFix, tpv: dict[str, Any], earlier_times: set[str]) -> str | None:
    """Why ``fix`` does not match gpsd's ``tpv``, or None when it does."""
    if int(fix.fix_mode) != tpv["mode"]:
        return f"mode {int(fix.fix_mode)} != {tpv['mode']}"
    if fix.time_utc_ns is not None:
        if tpv.get("time") != iso_utc(round(fix.time_utc_ns, -6)):
            return f"time {iso_utc(fix.time_utc_ns)} != {tpv.get('time')}"
    elif "time" in tpv and tpv["time"] not in earlier_times:
        return f"no time, gpsd has a new one {tpv['time']}"
    checks = (
        ("lat", deg(fix.lat_rad), 1e-6),
        ("lon", deg(fix.lon_rad), 1e-6),
        ("speed", fix.speed_mps, 0.0005 + 1e-9),  # gpsd prints 3 decimals
        ("track", None if fix.track_rad is None else deg(fix.track_rad), 1e-4 + 1e-9),
    )
    for key, ours, tol in checks:
        theirs = tpv.get(key)
        # We report what the receiver said in this cycle; gpsd also carries values over
        # from earlier cycles and derives speed from position changes.  So what we report
        # must be in gpsd's TPV and agree, and what gpsd leaves out we must not have.
        if ours is not None and theirs is None:
            return f"{key}: ours {ours}, gpsd has none"
        if ours is not None and theirs is not None:
            diff = abs(ours - theirs)
            if key == "track":
                diff = min(diff, 360.0 - diff)
            if diff > tol:
                return f"{key}: ours {ours}, gpsd {theirs}"
    return None


@pytest.mark.parametrize("log", LOGS, ids=[p.name for p in LOGS])
def test_capture_decodes_and_every_byte_is_accounted_for(log: Path) -> None:
    decoded = decode(log)
    assert decoded.frames, "no frame at all"
    stats = decoded.stats
    framed = sum(len(f.data) for f in decoded.frames)
    line_ends = decoded.payload.count(b"\r") + decoded.payload.count(b"\n")
    consumed_line_ends = sum(f.data.count(b"\r") + f.data.count(b"\n") for f in decoded.frames)
    slack = line_ends - consumed_line_ends  # CR/LF between sentences are not junk
    assert (
        framed + stats["bytes_dropped"]
        <= stats["bytes_in"]
        <= framed + stats["bytes_dropped"] + slack
    )


@pytest.mark.parametrize("log", NMEA_LOGS, ids=[p.name for p in NMEA_LOGS])
def test_accepted_and_rejected_sentences_match_gpsd(log: Path) -> None:
    """NMEA captures only: for SiRF binary the .chk holds NMEA gpsd synthesised."""
    decoded = decode(log)
    gpsd = read_chk(log.with_name(log.name + ".chk"))
    ours = [f.data for f in decoded.frames]
    assert ours == gpsd.accepted
    # ... and every other sentence start in the capture is one we reject (with a reason)
    assert decoded.stats["rejected"] == len(decoded.rejected)
    starts = re.findall(rb"\$(?=[^$\r\n])", decoded.payload)
    assert len(ours) + len(decoded.rejected) == len(starts)


def test_known_reject_counts() -> None:
    """The numbers in the corpus README: holux drops 1 (truncated), gp-320fw 46."""
    expected = {"holux-gm-210.log": 1, "gp-320fw-2019-04-07-coldboot.log": 46}
    for name, count in expected.items():
        decoded = decode(gpsd_corpus() / name)
        assert decoded.stats["rejected"] == count, name
    holux = decode(gpsd_corpus() / "holux-gm-210.log")
    assert [r for r, _ in holux.rejected] == ["no-checksum"]


@pytest.mark.parametrize("log", LOGS, ids=[p.name for p in LOGS])
def test_fixes_agree_with_gpsd_tpv(log: Path) -> None:
    decoded = decode(log)
    gpsd = read_chk(log.with_name(log.name + ".chk"))
    assert decoded.fixes, "no fix decoded"
    our_times = {
        iso_utc(round(f.time_utc_ns, -6)) for f in decoded.fixes if f.time_utc_ns is not None
    }
    gpsd_times = {t["time"] for _, t in gpsd.tpvs if "time" in t}
    missing = sorted(gpsd_times - our_times)
    if is_binary(decoded):
        # gpsd also makes TPVs from SiRF messages we do not decode (e.g. MID 67 of
        # SiRFstarV), so for binary captures most, not all, of its times must be ours.
        assert len(missing) <= len(gpsd_times) // 2, f"gpsd times we never report: {missing}"
    else:
        assert not missing, f"gpsd times we never report: {missing}"
    compared, earlier = 0, set[str]()
    previous_last = -1
    for fix in decoded.fixes:
        if is_binary(decoded):
            if fix.time_utc_ns is None:
                continue
            when = iso_utc(round(fix.time_utc_ns, -6))
            candidates = [t for _, t in gpsd.tpvs if t.get("time") == when]
        else:
            last = fix.stamp.arrival_ns
            candidates = [t for after, t in gpsd.tpvs if previous_last < after <= last]
            previous_last = last
        if candidates:
            reasons = [disagreement(fix, t, earlier) for t in candidates]
            assert None in reasons, f"{fix}\ndisagrees with every gpsd TPV of its cycle: {reasons}"
            compared += 1
        if fix.time_utc_ns is not None:
            earlier.add(iso_utc(round(fix.time_utc_ns, -6)))
    assert compared >= min(len(gpsd.tpvs), len(decoded.fixes)) // 2, (
        f"only {compared} of {len(decoded.fixes)} fixes had a gpsd TPV to compare with"
    )
