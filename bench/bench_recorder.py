"""Recorder throughput, CPU share at the design rates, bytes per hour; peer: the bare mcap Writer.

Three measurements, all on the same synthetic but realistic message mix
(IMU 100 Hz raw packet + decoded sample, compass 8 Hz raw + decoded, GPS
5 Hz raw NMEA + fix + time mark, satellites, PPS and clock state 1 Hz, fused
pose 100 Hz with its three Foxglove views, status 1 Hz):

1. sustained: as fast as possible, ``FileWriter`` (our encoding + mcap) in
   one thread, the bare ``mcap.writer.Writer`` given the same, already encoded
   payloads (the peer), and the threaded ``Recorder`` end to end (enqueue ->
   thread -> file); reading back, ours against mcap's reader;
2. design rates in real time: a ``Recorder`` fed at the design rates for
   ``--seconds``, flushing every 0.5 s with fsync, CPU of the recorder thread
   and of the write_* calls, drops, queue high water, bytes per hour;
3. design rates in simulated time: CPU seconds per hour of data for ours and
   for the peer, both flushing every 0.5 s of data time.
"""

from __future__ import annotations

import argparse
import math
import random
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import psutil
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from bench.report import write_section
from drivers.records import (
    ClockState,
    CompassReading,
    FixMode,
    GpsFix,
    GpsTimeMark,
    ImuSample,
    ImuVariant,
    PpsEdge,
    RawChunk,
    SatelliteInfo,
    SatelliteView,
    Stamp,
    TimeQuality,
)
from fusion.pose import Pose
from recorder import schemas, topics, views
from recorder.config import RecorderConfig
from recorder.reader import read_messages
from recorder.writer import FileWriter, Recorder

S = 1_000_000_000
UTC0 = 1_800_000_000 * S


@dataclass(frozen=True, slots=True)
class Item:
    t_ns: int  # offset from the start
    method: str  # FileWriter / Recorder method name
    args: tuple[Any, ...]


def design_rate_items(seconds: float, seed: int = 0) -> list[Item]:
    """The message mix of one vehicle at the design rates, in time order."""
    rng = random.Random(seed)
    items: list[Item] = []
    ticks = int(seconds * 200)  # 5 ms grid
    for k in range(ticks):
        t = k * 5_000_000
        st = Stamp(t, UTC0 + t, TimeQuality.PPS_LOCKED, 20_000)
        if k % 2 == 0:  # 100 Hz IMU and poses
            items.append(Item(t, "write_raw", (RawChunk("imu", t, rng.randbytes(24)),)))
            imu = ImuSample(
                st,
                ImuVariant.AA55,
                gyro_z=rng.gauss(0, 0.1),
                accel_x=rng.gauss(0, 1),
                accel_y=rng.gauss(0, 1),
                accel_z=rng.gauss(-9.81, 0.05),
                roll=0.0,
                pitch=0.0,
                temperature_c=25.0 + rng.random(),
                timer_raw=k % 65536,
                timer_ticks=k,
                status=0,
                part_number=0,
            )
            items.append(Item(t, "write_record", ("imu", imu)))
            items.append(Item(t, "write_pose", (_pose(UTC0 + t, rng),)))
        if k % 25 == 0:  # 8 Hz compass
            items.append(Item(t, "write_raw", (RawChunk("compass", t, rng.randbytes(20)),)))
            reading = CompassReading(st, rng.uniform(0, 6.28), rng.gauss(0, 0.02), 0.01)
            items.append(Item(t, "write_record", ("compass", reading)))
        if k % 40 == 0:  # 5 Hz GPS epoch: GGA + RMC sentences, a fix and a time mark
            items.append(Item(t, "write_raw", (RawChunk("gps", t, rng.randbytes(150)),)))
            fix = GpsFix(
                st,
                "nmea:GGA+RMC",
                UTC0 + t,
                FixMode.FIX_3D,
                math.radians(45 + rng.random() * 1e-4),
                math.radians(-75 + rng.random() * 1e-4),
                100.0,
                speed_mps=10.0,
                track_rad=1.0,
                num_sats=8,
                hdop=1.1,
            )
            items.append(Item(t, "write_record", ("gps", fix)))
            mark = GpsTimeMark(st, "nmea:RMC", UTC0 + t)
            items.append(Item(t, "write_record", ("gps", mark)))
        if k % 200 == 0:  # 1 Hz: satellites (GSV/GSA bytes), PPS, clock model, status
            items.append(Item(t, "write_raw", (RawChunk("gps", t, rng.randbytes(300)),)))
            sats = tuple(SatelliteInfo(p, 0.5, 1.0, 40.0, True) for p in range(1, 10))
            sv = SatelliteView(st, "nmea:GSV", sats)
            items.append(Item(t, "write_record", ("gps", sv)))
            items.append(Item(t, "write_pps", (PpsEdge(t, k // 200, "sim"),)))
            clock = ClockState(t, t, UTC0 + t, 3.5, TimeQuality.PPS_LOCKED, 900, k, 0, t, 18)
            items.append(Item(t, "write_clock", (clock,)))
            items.append(Item(t, "write_status", ({"daemon": "ok", "t": t},)))
    return items


def _pose(time_ns: int, rng: random.Random) -> Pose:
    return Pose(
        time_ns=time_ns,
        lat_rad=math.radians(45),
        lon_rad=math.radians(-75),
        north_m=rng.uniform(0, 100),
        east_m=rng.uniform(0, 100),
        vel_n=1.0,
        vel_e=2.0,
        heading_rad=rng.uniform(-3, 3),
        sigma_north_m=1.0,
        sigma_east_m=1.0,
        sigma_vel_n=0.1,
        sigma_vel_e=0.1,
        sigma_heading_rad=0.01,
        model_set="paper-ar",
        gps_age_s=0.2,
        time_quality=TimeQuality.PPS_LOCKED,
        origin_lat_rad=math.radians(45),
        origin_lon_rad=math.radians(-75),
    )


def _call(target: Any, item: Item) -> None:
    getattr(target, item.method)(*item.args)


# -- the peer: the bare mcap Writer given the same, pre-encoded messages ----------------


def _peer_messages(items: list[Item]) -> tuple[list[tuple[str, Any, bytes, int]], int]:
    """(topic, record or Foxglove message class (its schema), payload, log_time) for
    every MCAP message ours writes, encoded beforehand, so the peer pays only for the
    container."""
    out: list[tuple[str, Any, bytes, int]] = []
    for it in items:
        lt = UTC0 + it.t_ns
        a = it.args
        if it.method == "write_raw":
            out.append((topics.raw(a[0].port), a[0], schemas.encode_record(a[0]), lt))
        elif it.method == "write_record":
            port, rec = a
            out.append((topics.record(port, type(rec)), rec, schemas.encode_record(rec), lt))
            if isinstance(rec, GpsFix):
                loc = views.gps_location_bytes(rec, lt, port)
                assert loc is not None
                out.append((topics.location(port), LocationFix, loc, lt))
        elif it.method == "write_pose":
            pose = a[0]
            out.append((topics.POSE, pose, schemas.encode_record(pose), lt))
            out.append((topics.POSE_LOCATION, LocationFix, views.pose_location_bytes(pose), lt))
            in_frame, transform = views.pose_frame_bytes(pose)
            out.append((topics.POSE_LOCAL, PoseInFrame, in_frame, lt))
            out.append((topics.TF, FrameTransform, transform, lt))
        elif it.method in ("write_pps", "write_clock"):
            topic = topics.PPS if it.method == "write_pps" else topics.CLOCK
            out.append((topic, a[0], schemas.encode_record(a[0]), lt))
        elif it.method == "write_status":
            out.append((topics.STATUS, None, str(a[0]).encode(), lt))
    return out, len(out)


def _peer_write(path: Path, messages: list[tuple[str, Any, bytes, int]], flush_ns: int) -> None:
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, index_types=IndexType.ALL)
        w.start()
        channels: dict[str, int] = {}
        next_flush = flush_ns
        for topic, obj, data, lt in messages:
            cid = channels.get(topic)
            if cid is None:
                if obj is None:
                    sid = 0
                elif isinstance(obj, type):  # a Foxglove view's message class
                    sch = schemas.foxglove_schema(obj)
                    sid = w.register_schema(sch.name, sch.encoding, sch.data)
                else:
                    sch = schemas.own_schema(type(obj))
                    sid = w.register_schema(sch.name, sch.encoding, sch.data)
                cid = channels[topic] = w.register_channel(topic, "protobuf", sid)
            w.add_message(cid, log_time=lt, data=data, publish_time=lt)
            if flush_ns and lt - UTC0 >= next_flush:
                w.flush()
                next_flush += flush_ns
        w.finish()


def _ours_write(path: Path, items: list[Item], flush_ns: int) -> int:
    with open(path, "wb") as f:
        w = FileWriter(f, to_utc=lambda ns: UTC0 + ns)
        next_flush = flush_ns
        for it in items:
            _call(w, it)
            if flush_ns and it.t_ns >= next_flush:
                w.flush()
                next_flush += flush_ns
        w.finish()
        return sum(w.counts.values())


# -- measurements ------------------------------------------------------------------------


def sustained(tmp: Path, items: list[Item]) -> dict[str, float]:
    peer_msgs, n_msgs = _peer_messages(items)
    t = time.perf_counter()
    written = _ours_write(tmp / "ours.mcap", items, flush_ns=0)
    ours_s = time.perf_counter() - t
    assert written == n_msgs
    t = time.perf_counter()
    _peer_write(tmp / "peer.mcap", peer_msgs, flush_ns=0)
    peer_s = time.perf_counter() - t

    t = time.perf_counter()
    n_read = sum(1 for _ in read_messages(tmp / "ours.mcap"))
    read_s = time.perf_counter() - t
    t = time.perf_counter()
    with open(tmp / "ours.mcap", "rb") as f:
        n_peer_read = sum(1 for _ in make_reader(f).iter_messages(log_time_order=False))
    peer_read_s = time.perf_counter() - t
    assert n_read == n_peer_read == n_msgs

    rec = Recorder(
        RecorderConfig(
            directory=str(tmp / "rec"), min_free_mb=0, queue_size=len(items) + 10, fsync=False
        ),
        to_utc=lambda ns: UTC0 + ns,
    )
    time.sleep(0.2)  # let the thread open its file
    t = time.perf_counter()
    for it in items:
        _call(rec, it)
    enqueue_s = time.perf_counter() - t
    summary = rec.close()
    rec_s = time.perf_counter() - t
    rec_bytes = sum(Path(p).stat().st_size for p in summary["files"])
    return {
        "items": len(items),
        "messages": n_msgs,
        "ours_s": ours_s,
        "peer_s": peer_s,
        "ours_bytes": (tmp / "ours.mcap").stat().st_size,
        "peer_bytes": (tmp / "peer.mcap").stat().st_size,
        "recorder_s": rec_s,
        "recorder_enqueue_us": enqueue_s / len(items) * 1e6,
        "recorder_bytes": rec_bytes,
        "recorder_dropped": summary["dropped"],
        "read_s": read_s,
        "peer_read_s": peer_read_s,
    }


def _thread_cpu(native_id: int) -> float:
    for th in psutil.Process().threads():
        if th.id == native_id:
            return float(th.user_time + th.system_time)
    return 0.0


def real_time(tmp: Path, seconds: float) -> dict[str, float]:
    items = design_rate_items(seconds, seed=1)
    rec = Recorder(RecorderConfig(directory=str(tmp / "rt"), min_free_mb=0))
    thread = next(t for t in threading.enumerate() if t.name == "memsnav-recorder")
    time.sleep(0.2)
    assert thread.native_id is not None
    cpu0 = _thread_cpu(thread.native_id)
    start = time.monotonic_ns()
    # shift the synthetic times onto the real clock, so log times and pacing are live
    call_cpu = 0.0
    for it in items:
        delay = (start + it.t_ns - time.monotonic_ns()) / 1e9
        if delay > 0:
            time.sleep(delay)
        c = time.thread_time()
        _call(rec, _shifted(it, start))
        call_cpu += time.thread_time() - c
    wall = (time.monotonic_ns() - start) / 1e9
    cpu1 = _thread_cpu(thread.native_id)
    summary = rec.close()
    size = sum(Path(p).stat().st_size for p in summary["files"])
    messages = sum(summary["messages_by_topic"].values())
    return {
        "seconds": wall,
        "items": len(items),
        "messages": messages,
        "msg_per_s": messages / wall,
        "thread_cpu_share": (cpu1 - cpu0) / wall,
        "caller_cpu_share": call_cpu / wall,
        "bytes": size,
        "bytes_per_hour": size / wall * 3600,
        "dropped": summary["dropped"],
        "queue_high_water": summary["queue_high_water"],
        "flushes": summary["flushes"],
    }


def _shifted(it: Item, start: int) -> Item:
    """The item with its monotonic times moved to ``start``-relative real time."""
    a = it.args
    if it.method == "write_raw":
        c = a[0]
        return Item(it.t_ns, it.method, (RawChunk(c.port, start + c.arrival_ns, c.data),))
    if it.method == "write_record":
        port, rec = a
        stamp = Stamp(start + rec.stamp.arrival_ns, rec.stamp.time_ns, rec.stamp.quality)
        return Item(it.t_ns, it.method, (port, _replace_stamp(rec, stamp)))
    if it.method == "write_pps":
        e = a[0]
        return Item(it.t_ns, it.method, (PpsEdge(start + e.host_ns, e.sequence, e.source),))
    return it


def _replace_stamp(rec: Any, stamp: Stamp) -> Any:
    import dataclasses

    return dataclasses.replace(rec, stamp=stamp)


def simulated_hour_cpu(tmp: Path, minutes: float) -> dict[str, float]:
    items = design_rate_items(minutes * 60, seed=2)
    peer_msgs, _ = _peer_messages(items)
    c = time.process_time()
    n = _ours_write(tmp / "sim-ours.mcap", items, flush_ns=S // 2)
    ours_cpu = time.process_time() - c
    c = time.process_time()
    _peer_write(tmp / "sim-peer.mcap", peer_msgs, flush_ns=S // 2)
    peer_cpu = time.process_time() - c
    scale = 60 / minutes
    return {
        "minutes": minutes,
        "messages": n,
        "ours_cpu_per_hour_s": ours_cpu * scale,
        "peer_cpu_per_hour_s": peer_cpu * scale,
        "ours_bytes_per_hour": (tmp / "sim-ours.mcap").stat().st_size * scale,
        "peer_bytes_per_hour": (tmp / "sim-peer.mcap").stat().st_size * scale,
    }


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench recorder", description=__doc__)
    parser.add_argument("--seconds", type=float, default=20.0, help="real-time run length")
    parser.add_argument("--sustained-s", type=float, default=60.0, help="data seconds, part 1")
    parser.add_argument("--sim-minutes", type=float, default=10.0, help="data minutes, part 3")
    parser.add_argument("--no-report", action="store_true", help="do not touch BENCHMARKS.md")
    args = parser.parse_args(argv)
    load = psutil.getloadavg()[0]
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        a = sustained(tmp, design_rate_items(args.sustained_s))
        b = real_time(tmp, args.seconds)
        c = simulated_hour_cpu(tmp, args.sim_minutes)
    mb = 1e6
    md = f"""\
Recorder (`recorder.writer`) against the peer, the bare `mcap` 1.6 `Writer` given the same
messages already protobuf-encoded (zstd, 1 MiB chunks, all indexes, in both). The mix is one
vehicle at the design rates: IMU 100 Hz (raw packet + decoded), compass 8 Hz (raw + decoded),
GPS 5 Hz (raw NMEA, fix, time mark, LocationFix view), 1 Hz satellites/PPS/clock/status,
fused pose 100 Hz (memsnav.Pose + LocationFix + PoseInFrame + FrameTransform):
{a["messages"] / args.sustained_s:.0f} MCAP messages per second of data.
1-min load average at the start: {load:.2f} (the machine is shared with other engineers
building and testing, so absolute numbers are under load).

**1. Sustained, as fast as possible** ({a["messages"]} messages, {args.sustained_s:g} s of data)

| writer | messages/s | MB/s (file) | file bytes/message |
|---|---|---|---|
| ours, `FileWriter` (records -> protobuf -> MCAP), one thread | \
{a["messages"] / a["ours_s"]:,.0f} | {a["ours_bytes"] / a["ours_s"] / mb:.2f} | \
{a["ours_bytes"] / a["messages"]:.1f} |
| ours, `Recorder` end to end (write_* -> queue -> thread -> file) | \
{a["messages"] / a["recorder_s"]:,.0f} | {a["recorder_bytes"] / a["recorder_s"] / mb:.2f} | \
{a["recorder_bytes"] / a["messages"]:.1f} |
| peer, bare `mcap.writer.Writer`, payloads pre-encoded | \
{a["messages"] / a["peer_s"]:,.0f} | {a["peer_bytes"] / a["peer_s"] / mb:.2f} | \
{a["peer_bytes"] / a["messages"]:.1f} |

Reading the same file back: ours, `read_messages` (tolerant pass, payloads decoded to
records) {a["messages"] / a["read_s"]:,.0f} messages/s; peer, `mcap` `make_reader(f)
.iter_messages(log_time_order=False)` (payloads left as bytes)
{a["messages"] / a["peer_read_s"]:,.0f} messages/s.

A `Recorder.write_*` call (what the event loop pays) took {a["recorder_enqueue_us"]:.1f} µs;
drops with a queue as large as the burst: {a["recorder_dropped"]}. The sustained rate is
{a["messages"] / a["recorder_s"] / (a["messages"] / args.sustained_s):.0f}x the design rate.

**2. Design rates in real time** ({b["seconds"]:.1f} s, `Recorder` with the default config:
flush every 0.5 s with fsync)

| messages/s | recorder thread CPU | write_* calls CPU | drops | queue high water | \
bytes/hour |
|---|---|---|---|---|---|
| {b["msg_per_s"]:.0f} | {100 * b["thread_cpu_share"]:.2f} % of a core | \
{100 * b["caller_cpu_share"]:.2f} % | {b["dropped"]} | {b["queue_high_water"]} | \
{b["bytes_per_hour"] / mb:.0f} MB |

**3. Design rates, CPU per hour of data** ({c["minutes"]:g} simulated minutes, flush every
0.5 s of data time, no fsync)

| writer | CPU s per hour of data | share of a core | file MB per hour |
|---|---|---|---|
| ours, `FileWriter` | {c["ours_cpu_per_hour_s"]:.1f} | \
{100 * c["ours_cpu_per_hour_s"] / 3600:.2f} % | {c["ours_bytes_per_hour"] / mb:.0f} |
| peer, bare `Writer` (pre-encoded) | {c["peer_cpu_per_hour_s"]:.1f} | \
{100 * c["peer_cpu_per_hour_s"] / 3600:.2f} % | {c["peer_bytes_per_hour"] / mb:.0f} |

The difference between ours and the peer is the encoding of records into protobuf (generic,
field by field from the dataclasses) and the Foxglove view messages built per pose and fix.
The raw chunks here are random bytes (incompressible), so the bytes per hour are an upper
bound; real NMEA text and IMU packets compress better.
"""
    print(md)
    if not args.no_report:
        write_section("recorder", md)
    return 0
