"""The synchronous pipeline on the simulator's exact device bytes (offline, deterministic)."""

from __future__ import annotations

import heapq
import math
import re
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from functools import cache

import numpy as np
import pytest

from daemon.config import parse_config
from daemon.pipeline import NullOutput, Pipeline
from drivers.base import Decoder, Frame
from drivers.records import (
    ClockState,
    CompassReading,
    GpsFix,
    ImuSample,
    PpsEdge,
    Record,
    TimeQuality,
    TruthState,
)
from fusion.magnetic import MagneticModelError
from fusion.navigator import MagneticModel
from fusion.pose import Pose
from replay.sim.config import daemon_config_text
from replay.sim.devices import DEFAULT_PORTS, SIRF_GPS_PORT, DeviceStreams, device_streams
from replay.sim.sensors import GpsModel, simulate_drive
from replay.sim.trajectory import paper_drive

EARTH_RADIUS_M = 6_371_000.0


@dataclass
class Collect(NullOutput):
    records: list[tuple[str, Record]] = field(default_factory=list)
    poses: list[Pose] = field(default_factory=list)
    clocks: list[ClockState] = field(default_factory=list)
    raw: int = 0

    def on_raw(self, chunk: object) -> None:
        self.raw += 1

    def on_record(self, port: str, record: Record) -> None:
        self.records.append((port, record))

    def on_pose(self, pose: Pose) -> None:
        self.poses.append(pose)

    def on_clock(self, state: ClockState) -> None:
        self.clocks.append(state)


# The filter models GPS position errors as white (as the paper does); the simulated
# receiver does the same here, so the filter's covariance is a fair yardstick.
WHITE_GPS = GpsModel(horizontal_sigma_m=0.0, white_sigma_m=2.0)
GPS_SIGMA_KEY = "gps_position_sigma_m = 2.0\n"


@cache
def _streams(duration_s: float = 70.0, seed: int = 3) -> DeviceStreams:
    trajectory = paper_drive(seed, duration_s=duration_s)
    return device_streams(simulate_drive(trajectory, seed=seed, gps_model=WHITE_GPS))


def run(
    streams: DeviceStreams,
    pps: bool = True,
    wmm_declination: bool = False,
    magnetic_model: MagneticModel | None = None,
) -> tuple[Pipeline, Collect]:
    text = daemon_config_text(streams, pps_path="/unused" if pps else None)
    text = text.replace("[filter]\n", "[filter]\n" + GPS_SIGMA_KEY)
    if wmm_declination:
        text = re.sub(r"declination_deg = .*", 'declination_deg = "wmm"', text)
    config = parse_config(text + "\n[mqtt]\nenabled = false\n")
    out = Collect()
    pipe = Pipeline(config, [out], magnetic_model=magnetic_model)  # None: the WMM
    edges: list[PpsEdge] = list(streams.drive.pps) if pps else []
    items = heapq.merge(
        ((c.arrival_ns, 1, c) for c in streams.chunks()),
        ((e.host_ns, 0, e) for e in edges),
        key=lambda t: (t[0], t[1]),
    )
    for _, _, item in items:
        if isinstance(item, PpsEdge):
            pipe.pps(item)
        else:
            pipe.feed(item.port, item.arrival_ns, item.data)
    pipe.close()
    return pipe, out


def test_every_sample_decoded_and_stamped_on_gps_time() -> None:
    streams = _streams()
    pipe, out = run(streams)
    counts = Counter(type(r).__name__ for _, r in out.records)
    sent = streams.counts()
    assert counts["ImuSample"] == sent["imu"]
    assert counts["CompassReading"] == sent["compass"]
    assert counts["GpsFix"] == sent["gps"]
    for name in ("imu", "compass", "gps"):
        assert pipe.ports[name].framer.stats.rejected.total() == 0
    # Measurement-time error of the IMU and compass, once PPS-locked.
    truth = {name: [m.measured_utc_ns for m in s.messages] for name, s in streams.streams.items()}
    # IMU 24-byte packets at 38400 baud; compass lines of varying length at 19200 baud.
    for name, kind, limit_ns in (("imu", ImuSample, 100_000), ("compass", CompassReading, 400_000)):
        stamped = [r for p, r in out.records if p == name and isinstance(r, kind)]
        assert len(stamped) == len(truth[name])
        errs = [
            r.stamp.time_ns - t
            for r, t in zip(stamped, truth[name], strict=True)
            if r.stamp.quality == TimeQuality.PPS_LOCKED and r.stamp.time_ns is not None
        ]
        assert len(errs) > 0.8 * len(stamped)
        rms = math.sqrt(sum(e * e for e in errs[50:]) / len(errs[50:]))
        assert rms < limit_ns, f"{name}: RMS {rms / 1e3:.0f} us"
    fixes = [r for _, r in out.records if isinstance(r, GpsFix)]
    assert all(f.stamp.time_ns == f.time_utc_ns for f in fixes[5:])
    assert out.clocks and out.clocks[-1].quality == TimeQuality.PPS_LOCKED


def pose_errors(poses: list[Pose], truth: list[TruthState]) -> list[tuple[float, float, Pose]]:
    """(north, east) error in m of each pose against the truth interpolated at its time."""
    t = np.array([x.time_ns for x in truth], dtype=np.float64)
    lat = np.array([x.lat_rad for x in truth])
    lon = np.array([x.lon_rad for x in truth])
    out = []
    for pose in poses:
        if not t[0] <= pose.time_ns <= t[-1]:
            continue
        ref_lat = float(np.interp(pose.time_ns, t, lat))
        ref_lon = float(np.interp(pose.time_ns, t, lon))
        d_n = (pose.lat_rad - ref_lat) * EARTH_RADIUS_M
        d_e = (pose.lon_rad - ref_lon) * EARTH_RADIUS_M * math.cos(ref_lat)
        out.append((d_n, d_e, pose))
    return out


def test_poses_track_truth_within_three_sigma() -> None:
    streams = _streams()
    pipe, out = run(streams)
    assert pipe.filter.predicts > 1000 and out.poses
    errors = pose_errors(out.poses[len(out.poses) // 4 :], streams.drive.truth)
    assert len(errors) > 500
    outside = [
        (d_n, d_e, p)
        for d_n, d_e, p in errors
        if abs(d_n) > 3 * p.sigma_north_m or abs(d_e) > 3 * p.sigma_east_m
    ]
    assert len(outside) / len(errors) < 0.01, f"{len(outside)} of {len(errors)} outside 3 sigma"


def test_replaying_the_same_bytes_gives_the_same_poses() -> None:
    streams = _streams()
    _, first = run(streams)
    _, second = run(streams)
    assert first.poses == second.poses
    assert [r for _, r in first.records] == [r for _, r in second.records]


def test_without_pps_time_is_nmea_only() -> None:
    pipe, out = run(_streams(), pps=False)
    imu = [r for _, r in out.records if isinstance(r, ImuSample)]
    assert {r.stamp.quality for r in imu[200:]} == {TimeQuality.NMEA_ONLY}
    assert pipe.filter.predicts > 1000


def test_sirf_binary_receiver_locks_and_labels_seconds() -> None:
    # MID 52 (PPS time) and MID 41 instead of NMEA: the same timebase, whole seconds right.
    trajectory = paper_drive(4, duration_s=10.0, static_start_s=10.0, static_end_s=2.0)
    drive = simulate_drive(trajectory, seed=4, gps_model=WHITE_GPS)
    streams = device_streams(drive, {**DEFAULT_PORTS, "gps": SIRF_GPS_PORT})
    pipe, out = run(streams)
    assert pipe.timebase.stats.marks > 20
    truth = [m.measured_utc_ns for m in streams.streams["imu"].messages]
    stamped = [r for p, r in out.records if p == "imu" and isinstance(r, ImuSample)]
    errors = [
        abs(r.stamp.time_ns - t)
        for r, t in zip(stamped, truth, strict=True)
        if r.stamp.quality == TimeQuality.PPS_LOCKED and r.stamp.time_ns is not None
    ]
    assert len(errors) > 300
    assert max(errors[50:]) < 1_000_000  # a wrong second would be 1e9
    assert out.poses


def test_declination_from_the_magnetic_model_at_the_first_fix() -> None:
    """declination_deg = "wmm": the WMM at the first GPS fix gives the same headings as
    the declination configured by hand (the simulator's compass uses the WMM too)."""
    streams = _streams()
    configured_pipe, configured = run(streams)
    pipe, from_model = run(streams, wmm_declination=True)
    assert len(from_model.poses) == len(configured.poses) > 100
    worst = max(
        abs(math.remainder(a.heading_rad - b.heading_rad, math.tau))
        for a, b in zip(configured.poses, from_model.poses, strict=True)
    )
    assert worst < math.radians(0.01)
    status = pipe.status_dict(0)["filter"]
    assert isinstance(status, dict) and status["declination_error"] is None
    expected = configured_pipe.status_dict(0)["filter"]["declination_deg"]  # type: ignore[index]
    assert status["declination_deg"] == pytest.approx(expected, abs=0.002)


def test_a_declination_the_magnetic_model_refuses_is_reported_and_costs_only_the_compass() -> None:
    streams = _streams()
    asked: list[int] = []

    def refusing(lat_deg: float, lon_deg: float, alt_m: float, utc_ns: int) -> float:
        asked.append(utc_ns)
        raise MagneticModelError("2031-01-01 is outside the WMM-2025 life span 2025-2030")

    pipe, out = run(streams, wmm_declination=True, magnetic_model=refusing)
    status = pipe.status_dict(0)["filter"]
    assert isinstance(status, dict)
    assert len(asked) == 1 and "life span" in str(status["declination_error"])
    assert status["declination_deg"] is None and status["errors"] == 0
    assert status["updates"]["GpsFix"] > 50  # type: ignore[index]
    # summed while static (for a compass heading), then refused: no declination to add
    assert status["rejected_updates"]["CompassReading"] > 300  # type: ignore[index]
    assert len(out.poses) > 100


class _FailsEveryThird:
    """A port's decoder failing on every third frame: after some records (a generator)
    or before any (an exception straight from decode)."""

    def __init__(self, decoder: Decoder) -> None:
        self.decoder, self.frames, self.records = decoder, 0, 0

    def decode(self, frame: Frame) -> Iterable[Record]:
        self.frames += 1
        records = list(self.decoder.decode(frame))
        if self.frames % 3:
            self.records += len(records)
            return records
        if self.frames % 2:
            raise ValueError("a decoder bug")
        return self._fails_after_the_first(records)

    @staticmethod
    def _fails_after_the_first(records: list[Record]) -> Iterator[Record]:
        yield from records[:1]
        raise ValueError("a decoder bug, a record already given")


def test_a_failing_decoder_drops_its_frame_counted_and_the_rest_goes_on() -> None:
    streams = _streams(duration_s=20.0)
    text = daemon_config_text(streams, pps_path=None)
    config = parse_config(text + "\n[mqtt]\nenabled = false\n")
    out = Collect()
    pipe = Pipeline(config, [out])
    flaky = {name: _FailsEveryThird(state.decoder) for name, state in pipe.ports.items()}
    for name, state in pipe.ports.items():
        state.decoder = flaky[name]
    for chunk in streams.chunks():
        pipe.feed(chunk.port, chunk.arrival_ns, chunk.data)
    summary = pipe.close()
    got = Counter(port for port, _ in out.records)
    for name, decoder in flaky.items():
        assert decoder.frames > 30
        assert pipe.ports[name].decode_errors == decoder.frames // 3
        assert summary["ports"][name]["decode_errors"] == decoder.frames // 3  # type: ignore[index]
        assert got[name] == decoder.records  # a failed frame gives none of its records
    assert pipe.filter.predicts > 0
