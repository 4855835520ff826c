"""Raw round trip: decoding a recording's raw channels with the drivers' framers and
decoders yields exactly the decoded channels that were recorded.

Runs over every protocol of the drivers registry whose package is present.
"""

from __future__ import annotations

import importlib.util
import math
import random
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from drivers import registry
from drivers.records import CompassReading, ImuSample, ImuVariant, MagneticField, Record, Stamp
from recorder.config import RecorderConfig
from recorder.reader import read_messages
from recorder.writer import Recorder
from tests.recorder.helpers import assert_independent_reader_agrees
from tests.support.shared import gpsd_corpus


def _corpus(*names: str) -> bytes:
    """gpsd captures without gpsd's '#' header lines."""
    out = b""
    for name in names:
        data = (gpsd_corpus() / name).read_bytes()
        out += b"".join(
            line for line in data.splitlines(keepends=True) if not line.startswith(b"#")
        )
    return out


def _encoded(protocol: str, records: list[Record], junk_every: int = 7) -> bytes:
    rng = random.Random(protocol)
    out = b""
    for i, record in enumerate(records):
        if i % junk_every == 3:
            out += rng.randbytes(rng.randrange(1, 9))  # line noise: the framer must resync
        out += registry.encode(protocol, record)
    return out


def _imu_stream() -> bytes:
    rng = random.Random(1)
    records: list[Record] = [
        ImuSample(
            Stamp(0),
            ImuVariant.AA55,
            gyro_z=rng.uniform(-1, 1),
            accel_x=rng.uniform(-5, 5),
            accel_y=rng.uniform(-5, 5),
            accel_z=rng.uniform(-11, -8),
            temperature_c=rng.uniform(0, 40),
            timer_raw=(100 * i) % 65536,
        )
        for i in range(300)
    ]
    return _encoded("rga300ca", records)


def _compass_stream() -> bytes:
    rng = random.Random(2)
    records: list[Record] = []
    for i in range(120):
        records.append(
            CompassReading(
                Stamp(0),
                math.radians(rng.uniform(0, 359.9)),
                math.radians(rng.uniform(-30, 30)),
                math.radians(rng.uniform(-30, 30)),
            )
        )
        if i % 10 == 0:
            records.append(MagneticField(Stamp(0), rng.randrange(-2000, 2000), 5, -7))
    supported = []
    for r in records:
        try:
            registry.encode("hmr3300", r)
        except (TypeError, ValueError):
            continue  # the encoder does not write this record type
        supported.append(r)
    return _encoded("hmr3300", supported)


BYTE_SOURCES: dict[str, Callable[[], bytes]] = {
    "nmea": lambda: _corpus("holux-gm-210.log", "gp-320fw-2019-04-07-coldboot.log"),
    "sirf": lambda: _corpus("bu303b-nofix.log"),
    "gps": lambda: _corpus("bu303b-nofix.log", "holux-gm-210.log", "bu303b-nofix.log"),
    "rga300ca": _imu_stream,
    "hmr3300": _compass_stream,
}
AVAILABLE = [p for p, module in registry.PROTOCOLS.items() if importlib.util.find_spec(module)]


def test_every_registry_protocol_has_a_byte_source() -> None:
    assert set(registry.PROTOCOLS) == set(BYTE_SOURCES)
    assert "nmea" in AVAILABLE and "rga300ca" in AVAILABLE


def _chunks(data: bytes, seed: int) -> list[tuple[bytes, int]]:
    """Random read() sizes with increasing arrival times, as a serial port gives them."""
    rng = random.Random(seed)
    out, pos, t = [], 0, time.monotonic_ns()
    while pos < len(data):
        n = rng.randrange(1, 80)
        out.append((data[pos : pos + n], t))
        pos += n
        t += rng.randrange(10_000, 5_000_000)
    return out


@pytest.mark.parametrize("protocol", AVAILABLE)
def test_raw_channel_decodes_to_the_recorded_channels(tmp_path: Path, protocol: str) -> None:
    port = f"dev_{protocol}"
    rec = Recorder(RecorderConfig(directory=str(tmp_path), min_free_mb=0))
    framer, decoder = registry.make_framer(protocol), registry.make_decoder(protocol)
    live: list[Record] = []
    from drivers.records import RawChunk

    for data, arrival in _chunks(BYTE_SOURCES[protocol](), seed=len(protocol)):
        rec.write_raw(RawChunk(port, arrival, data))
        for frame in framer.feed(data, arrival):
            for record in decoder.decode(frame):
                live.append(record)
                rec.write_record(port, record)
    for frame in framer.flush():
        for record in decoder.decode(frame):
            live.append(record)
            rec.write_record(port, record)
    summary = rec.close()
    assert summary["dropped"] == 0
    (path,) = summary["files"]
    assert len(live) > 10

    recorded = [
        m.record
        for m in read_messages(path)
        if m.topic.startswith(f"/{port}/") and m.topic not in (f"/{port}/raw", f"/{port}/location")
    ]
    assert recorded == live
    # ... and the raw channel alone gives exactly those records again
    framer, decoder = registry.make_framer(protocol), registry.make_decoder(protocol)
    replayed: list[Record] = []
    for m in read_messages(path, topics=[f"/{port}/raw"]):
        chunk = m.record
        for frame in framer.feed(chunk.data, chunk.arrival_ns):
            replayed.extend(decoder.decode(frame))
    for frame in framer.flush():
        replayed.extend(decoder.decode(frame))
    assert replayed == recorded
    assert_independent_reader_agrees(path)
