"""Decode throughput per protocol (frames/s), beside plain pynmea2 on the same NMEA input.

Every protocol in ``drivers.registry`` is measured end to end (framer fed in
4 KiB chunks, then the decoder on every frame).  The streams are made by the
protocols' own encoders: a SiRF Star II-like 1 Hz cycle for NMEA
(GGA, GSA, RMC, and 3 GSV every 5 s), MIDs 41, 4, 2, 7 and 52 for SiRF, both
interleaved for ``gps``, IMU packets for the RGA300CA and heading lines for the
HMR3300.  The peer: ``pynmea2.parse`` on every line of the NMEA stream
(bytes decoded and split, as it needs ``str`` lines).

Targets (issue 2): NMEA within 1.3x pynmea2's time per sentence, RGA300CA
>= 200,000 packets/s, SiRF >= 100,000 frames/s.  Exit status 1 when missed.
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import os
from collections.abc import Callable, Mapping

import pynmea2

from bench.report import write_section
from bench.timing import best_of
from drivers import gpstime, registry
from drivers.records import (
    ClockStatus,
    CompassReading,
    FixMode,
    GpsFix,
    GpsTimeMark,
    ImuSample,
    ImuVariant,
    SatelliteInfo,
    SatelliteView,
    Stamp,
)

STAMP = Stamp(0)
T0 = gpstime.utc_datetime_to_ns(dt.datetime(2025, 7, 8, 12))
CHUNK = 4096


def _fix(i: int) -> GpsFix:
    return GpsFix(
        STAMP, "bench", T0 + i * gpstime.NS_PER_S, FixMode.FIX_3D,
        lat_rad=math.radians(48.1 + i * 1e-6), lon_rad=math.radians(11.5 - i * 1e-6),
        alt_m=500.0 + (i % 7), speed_mps=12.5, track_rad=math.radians(i % 360), vel_d=0.0,
        num_sats=7, hdop=1.2, pdop=2.1,
    )  # fmt: skip


def _view(i: int) -> SatelliteView:
    sats = tuple(SatelliteInfo(p, math.radians(10 + 5 * p % 80), math.radians(15 * p % 360),
                               30.0 + p % 15, p % 2 == 0) for p in range(1, 11))  # fmt: skip
    return SatelliteView(STAMP, "bench", sats)


def nmea_stream(cycles: int) -> bytes:
    out = []
    for i in range(cycles):
        out.append(registry.encode("nmea", _fix(i)))
        if i % 5 == 0:
            out.append(registry.encode("nmea", _view(i)))
    return b"".join(out)


def sirf_stream(cycles: int) -> bytes:
    mid41: Mapping[str, object] = {"fix_from": "mid41"}
    out = []
    for i in range(cycles):
        fix = _fix(i)
        out += [
            registry.encode("sirf", fix, mid41),
            registry.encode("sirf", _view(i)),
            registry.encode("sirf", fix),
            registry.encode("sirf", ClockStatus(STAMP, 2374, 216000.0 + i, 7, 94000.0, 1200.0, i)),
            registry.encode("sirf", GpsTimeMark(STAMP, "bench", T0 + (i + 1) * gpstime.NS_PER_S)),
        ]
    return b"".join(out)


def gps_stream(cycles: int) -> bytes:
    half = cycles // 2
    nmea, sirf = nmea_stream(half), sirf_stream(half)
    return b"".join(
        (
            nmea[i * len(nmea) // 10 : (i + 1) * len(nmea) // 10]
            + sirf[i * len(sirf) // 10 : (i + 1) * len(sirf) // 10]
        )
        for i in range(10)
    )  # fmt: skip  (cut at arbitrary bytes: the framer must resync between formats)


def imu_stream(n: int) -> bytes:
    return b"".join(
        registry.encode(
            "rga300ca",
            ImuSample(
                STAMP,
                ImuVariant.AA55,
                gyro_z=0.01 * (i % 50),
                accel_x=0.1,
                accel_y=-0.2,
                accel_z=9.8,
                roll=0.01,
                pitch=-0.02,
                temperature_c=25.0,
                timer_raw=i % 65536,
                status=0,
                part_number=300,
            ),
        )
        for i in range(n)
    )


def compass_stream(n: int) -> bytes:
    return b"".join(
        registry.encode("hmr3300", CompassReading(STAMP, math.radians(i % 360), 0.01, -0.02))
        for i in range(n)
    )


STREAMS: dict[str, Callable[[int], bytes]] = {
    "nmea": nmea_stream,
    "sirf": sirf_stream,
    "gps": gps_stream,
    "rga300ca": imu_stream,
    "hmr3300": compass_stream,
}
SIZES = {"nmea": 4000, "sirf": 4000, "gps": 4000, "rga300ca": 40000, "hmr3300": 20000}


def ours(protocol: str, data: bytes) -> tuple[int, int]:
    framer = registry.make_framer(protocol)
    decoder = registry.make_decoder(protocol)
    frames = records = 0
    for at in range(0, len(data), CHUNK):
        for frame in framer.feed(data[at : at + CHUNK]):
            frames += 1
            records += len(list(decoder.decode(frame)))
    for frame in framer.flush():
        frames += 1
        records += len(list(decoder.decode(frame)))
    flush = getattr(decoder, "flush", None)
    if flush is not None:
        records += len(flush())
    return frames, records


def pynmea2_parse(data: bytes) -> int:
    n = 0
    for line in data.decode("ascii").splitlines():
        pynmea2.parse(line, check=True)
        n += 1
    return n


# What a pynmea2 user reads to get the values our decoder delivers (lazy conversions).
PYNMEA2_FIELDS = {
    "GGA": ("timestamp", "latitude", "longitude", "gps_qual", "num_sats", "horizontal_dil",
            "altitude"),
    "RMC": ("timestamp", "status", "latitude", "longitude", "spd_over_grnd", "true_course",
            "datestamp"),
    "GSA": ("mode_fix_type", "pdop", "hdop", "vdop", *(f"sv_id{i:02d}" for i in range(1, 13))),
    "GSV": ("num_messages", "msg_num", *(f"{n}_{i}" for i in range(1, 5)
            for n in ("sv_prn_num", "elevation_deg", "azimuth", "snr"))),
}  # fmt: skip


def pynmea2_parse_and_read(data: bytes) -> int:
    n = 0
    for line in data.decode("ascii").splitlines():
        msg = pynmea2.parse(line, check=True)
        for name in PYNMEA2_FIELDS.get(msg.sentence_type, ()):
            getattr(msg, name)
        n += 1
    return n


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench decode", description=__doc__)
    parser.add_argument("--scale", type=float, default=1.0, help="stream sizes x this")
    parser.add_argument("--repeat", type=int, default=5, help="best of N runs")
    parser.add_argument("--no-write", action="store_true", help="print only, leave BENCHMARKS.md")
    args = parser.parse_args(argv)

    load = os.getloadavg()
    rows, results = [], {}
    for protocol in registry.PROTOCOLS:
        data = STREAMS[protocol](max(10, int(SIZES[protocol] * args.scale)))
        frames, records = ours(protocol, data)
        seconds = best_of(args.repeat, lambda p=protocol, d=data: ours(p, d))  # type: ignore[misc]
        results[protocol] = (frames, seconds)
        rows.append(
            f"| {protocol} | {len(data):,} | {frames:,} | {records:,} | {frames / seconds:,.0f} "
            f"| {seconds / frames * 1e6:.2f} |"
        )
        print(rows[-1])
    # The ratio that matters is measured interleaved (ours, peer, ours, ...), so that
    # load from other jobs on this shared machine hits both alike.
    nmea_data = STREAMS["nmea"](max(10, int(SIZES["nmea"] * args.scale)))
    lines = pynmea2_parse(nmea_data)
    ours_s = peer_s = read_s = math.inf
    for _ in range(args.repeat * 2):
        ours_s = min(ours_s, best_of(1, lambda: ours("nmea", nmea_data)))
        peer_s = min(peer_s, best_of(1, lambda: pynmea2_parse(nmea_data)))
        read_s = min(read_s, best_of(1, lambda: pynmea2_parse_and_read(nmea_data)))
    results["nmea"] = (results["nmea"][0], ours_s)
    rows.append(
        f"| nmea (interleaved with the peer; the ratio's figure) | {len(nmea_data):,} "
        f"| {results['nmea'][0]:,} | - | {results['nmea'][0] / ours_s:,.0f} "
        f"| {ours_s / results['nmea'][0] * 1e6:.2f} |"
    )
    print(rows[-1])
    for name, secs in (
        ("pynmea2.parse (peer, NMEA input)", peer_s),
        ("pynmea2.parse + reading the same fields", read_s),
    ):
        rows.append(
            f"| {name} | {len(nmea_data):,} | {lines:,} | {lines:,} "
            f"| {lines / secs:,.0f} | {secs / lines * 1e6:.2f} |"
        )
        print(rows[-1])
    read_ratio = (ours_s / results["nmea"][0]) / (read_s / lines)
    nmea_frames, nmea_s = results["nmea"]
    ratio = (nmea_s / nmea_frames) / (peer_s / lines)
    sirf_rate = results["sirf"][0] / results["sirf"][1]
    imu_rate = results["rga300ca"][0] / results["rga300ca"][1]
    targets = [
        ("NMEA time per sentence vs pynmea2.parse", f"{ratio:.2f}x", "<= 1.3x", ratio <= 1.3),
        ("(for reference) vs pynmea2.parse + field reads", f"{read_ratio:.2f}x", "-", None),
        ("SiRF frames/s", f"{sirf_rate:,.0f}", ">= 100,000", sirf_rate >= 100_000),
        ("RGA300CA packets/s", f"{imu_rate:,.0f}", ">= 200,000", imu_rate >= 200_000),
    ]
    md = [
        "## Decode throughput (`python -m bench decode`)",
        "",
        "Framer (4 KiB chunks) + decoder, end to end, least CPU time (`process_time`) of "
        f"{args.repeat} runs, since the machine was shared with other engineers' jobs (load "
        "average 4-8 on 2 cores; wall times were 2-4x worse and erratic). Streams are made "
        "by the protocols' own encoders. Our NMEA path is framing and checksum, strict "
        "conversion of every field and the epoch assembler that builds one `GpsFix` and one "
        "`GpsTimeMark` per cycle; the peer is `pynmea2.parse(line, check=True)` on every "
        "line of the same bytes (decode + split included), run interleaved with ours. "
        "pynmea2's parse converts nothing (fields stay strings until read), so a second "
        "row reads the fields our decoder delivers.",
        "",
        "Where our NMEA time goes (profiled with pyinstrument): about a quarter in the "
        "framer (one `split` of each chunk into CR LF lines, `translate` to check a line's "
        "bytes, checksums from one running XOR of the chunk, a `Frame` named tuple per "
        "sentence), the rest in strict conversion of every field and in building the frozen "
        "records of the shared vocabulary (one `GpsFix` of 20 fields, one `GpsTimeMark` per "
        "cycle, a `SatelliteInfo` per satellite), which plain parsing does not do, through "
        "the frozen dataclasses' own `__init__` (one `object.__setattr__` per field; the "
        "`__class__`-switch builder that was 2-3x cheaper went with the 50k/s replay "
        "target). Records "
        "of the same chunk share one `Stamp`: here every chunk arrives at time 0 (as in "
        "`memsnav decode` of a file), so all do; on a live port, where a cycle spans "
        "several reads, fewer do. Before this hot-path work the NMEA ratio was 2.05x "
        "(9.3 vs 4.5 us per sentence, same bench).",
        "",
        f"Load average when this run started: {load[0]:.1f} (1 min), {load[2]:.1f} (15 min).",
        "",
        "| protocol | bytes | frames | records | frames/s | us/frame |",
        "|---|---:|---:|---:|---:|---:|",
        *rows,
        "",
        "| target | measured | wanted | met |",
        "|---|---:|---:|---|",
        *(
            f"| {name} | {got} | {want} | {'-' if ok is None else 'yes' if ok else 'NO'} |"
            for name, got, want, ok in targets
        ),
    ]
    text = "\n".join(md)
    print(text)
    if not args.no_write:
        write_section("decode", text)
    return 0 if all(ok for *_, ok in targets if ok is not None) else 1
