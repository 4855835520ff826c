"""The synchronous, deterministic core shared by the live daemon and replay.

bytes -> framers -> records -> timebase stamps -> filter -> outputs.

No asyncio and no clock reads in here: every time comes in as an argument
(``arrival_ns`` of a chunk, ``host_ns`` of a PPS edge or a status request),
so replaying a recording gives the same poses bit for bit.  The live runtime
(:mod:`daemon.runtime`) calls :meth:`Pipeline.feed` from its readers and
:meth:`Pipeline.pps` from its PPS source; replay calls the same methods from
an MCAP file.

The filter predicts on every IMU sample and is updated by every GPS fix and
compass reading (records handed to it carry ``stamp.time_ns``, and never go
back in time).  Poses leave at ``[daemon] pose_rate_hz`` on a grid of the
measurement time, each right after the IMU sample that crosses a grid line.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from operator import attrgetter
from pathlib import Path
from typing import Protocol, cast

from daemon.arrival import PeriodicSmoother, first_byte_host_ns, frame_end_offsets
from daemon.config import Config, DeviceConfig
from daemon.timebase import Timebase
from drivers import registry
from drivers.base import Decoder, Frame, Framer
from drivers.records import (
    ClockState,
    CompassReading,
    GpsFix,
    GpsTimeMark,
    ImuSample,
    PpsEdge,
    RawChunk,
    Record,
    Stamp,
    TimeQuality,
)
from fusion import models as fusion_models
from fusion import sensor_model as fusion_sensor_model
from fusion.navigator import MagneticModel, Navigator
from fusion.pose import Pose
from fusion.stage import FilterStage, NavigatorFactory, StageCounters, navigators

MAX_GPS_TIME_DISAGREEMENT_NS = 2_000_000_000  # a fix whose own time is further off: arrival used


class PipelineOutput(Protocol):
    """Where the pipeline's results go (recorder, MQTT, replay's collectors)."""

    def on_raw(self, chunk: RawChunk) -> None: ...
    def on_record(self, port: str, record: Record) -> None: ...
    def on_pps(self, edge: PpsEdge) -> None: ...
    def on_clock(self, state: ClockState) -> None: ...
    def on_pose(self, pose: Pose) -> None: ...
    def on_status(self, status: dict[str, object]) -> None: ...


class NullOutput:
    """An output that ignores everything; subclass and override what you need."""

    def on_raw(self, chunk: RawChunk) -> None:
        pass

    def on_record(self, port: str, record: Record) -> None:
        pass

    def on_pps(self, edge: PpsEdge) -> None:
        pass

    def on_clock(self, state: ClockState) -> None:
        pass

    def on_pose(self, pose: Pose) -> None:
        pass

    def on_status(self, status: dict[str, object]) -> None:
        pass


@dataclass(slots=True)
class PortState:
    """One device's framer, decoder, smoothing and counters."""

    name: str
    device: DeviceConfig
    framer: Framer
    decoder: Decoder
    smoothers: dict[str, PeriodicSmoother] = field(default_factory=dict)
    chunks: int = 0
    bytes_in: int = 0
    records: Counter[str] = field(default_factory=Counter)
    last_arrival_ns: int | None = None
    last_record_ns: int | None = None  # arrival of the newest decoded record
    decode_errors: int = 0
    latency_ns: int = 0  # device.latency_ns, kept (the property rounds on every read)
    periodic: bool = False  # device.timing == "periodic"


def load_sensor_model(name_or_path: str) -> fusion_sensor_model.SensorModel:
    """A shipped model by name, or a model TOML file by path."""
    if name_or_path.endswith(".toml") or "/" in name_or_path:
        return fusion_sensor_model.load(Path(name_or_path))
    return fusion_models.load_default(name_or_path)


class Pipeline:
    """framers -> records -> timebase -> filter -> outputs, driven by the caller's times."""

    def __init__(
        self,
        config: Config,
        outputs: Sequence[PipelineOutput] = (),
        *,
        free_running_offset_ns: int | None = None,
        navigator_factory: NavigatorFactory | None = None,
        sensor_model: fusion_sensor_model.SensorModel | None = None,
        magnetic_model: MagneticModel | None = None,
    ) -> None:
        """``magnetic_model``: declination at the first GPS fix when the config leaves
        ``filter.declination_deg`` unset (the face passes the calibration toolkit's WMM).
        ``navigator_factory``: where the filter stage gets its navigators (default: of
        ``config.filter`` and the sensor model); tests hand in faulty ones here."""
        self.config = config
        self.outputs = list(outputs)
        self.timebase = Timebase(config.timebase, free_running_offset_ns)
        self.ports: dict[str, PortState] = {}
        for name, device in config.devices.items():
            options = device.options
            self.ports[name] = PortState(
                name=name,
                device=device,
                framer=registry.make_framer(device.protocol, options),
                decoder=registry.make_decoder(device.protocol, options),
                latency_ns=device.latency_ns,
                periodic=device.timing == "periodic",
            )
        self.stage: FilterStage | None = None
        if config.daemon.run_filter:
            if navigator_factory is None:
                model = sensor_model or load_sensor_model(config.daemon.sensor_model)
                navigator_factory = navigators(config.filter, model, magnetic_model=magnetic_model)
            rate = config.daemon.pose_rate_hz
            self.stage = FilterStage(
                navigator_factory, pose_period_ns=round(1e9 / rate) if rate > 0 else 0
            )
        self.filter = StageCounters() if self.stage is None else self.stage.counters
        self.pps_edges = 0
        self.last_pose: Pose | None = None
        self.last_imu_host_ns: int | None = None
        self._last_clock_quality = TimeQuality.NONE
        self.closed = False

    # -- inputs --------------------------------------------------------------

    def feed(self, port: str, arrival_ns: int, data: bytes) -> None:
        """One chunk of bytes as read from ``port`` at host time ``arrival_ns``."""
        state = self.ports[port]
        state.chunks += 1
        state.bytes_in += len(data)
        state.last_arrival_ns = arrival_ns
        chunk = RawChunk(port, arrival_ns, data)
        for out in self.outputs:
            out.on_raw(chunk)
        frames = state.framer.feed(data, arrival_ns)
        if not frames:
            return
        baud, latency_ns = state.device.baud, state.latency_ns
        for frame, after in zip(frames, frame_end_offsets(data, frames), strict=True):
            first_byte = first_byte_host_ns(arrival_ns, after, len(frame.data), baud, latency_ns)
            for record in _decode(state, frame):
                self._record(state, record, first_byte)

    def pps(self, edge: PpsEdge) -> None:
        """One PPS assert edge (``host_ns`` on the host monotonic scale)."""
        self.pps_edges += 1
        for out in self.outputs:
            out.on_pps(edge)
        accepted = self.timebase.pps(edge)
        quality = self.timebase.quality(edge.host_ns)
        if accepted or quality != self._last_clock_quality:
            self._last_clock_quality = quality
            clock = self.timebase.state(edge.host_ns)
            for out in self.outputs:
                out.on_clock(clock)

    def feed_record(self, port: str, record: Record) -> None:
        """A record decoded and stamped already (decoded replay): to the outputs and the
        filter, as the pipeline's own records after decoding and stamping."""
        for out in self.outputs:
            out.on_record(port, record)
        stage = self.stage
        if stage is None:
            return
        if isinstance(record, ImuSample):
            self._pose(stage.imu(record))
        elif isinstance(record, GpsFix | CompassReading):
            stage.measurement(record)

    @property
    def navigator(self) -> Navigator | None:
        """The filter stage's navigator of the moment (a fault replaces it)."""
        return None if self.stage is None else self.stage.navigator

    def status(self, host_ns: int) -> dict[str, object]:
        """The pipeline's health at host time ``host_ns``; also sent to the outputs."""
        status = self.status_dict(host_ns)
        for out in self.outputs:
            out.on_status(status)
        return status

    def status_dict(self, host_ns: int) -> dict[str, object]:
        ports: dict[str, object] = {}
        for name, st in self.ports.items():
            stats = st.framer.stats
            ports[name] = {
                "protocol": st.device.protocol,
                "bytes": st.bytes_in,
                "records": dict(sorted(st.records.items())),
                "frames": sum(stats.frames.values()),
                "rejected": sum(stats.rejected.values()),
                "bytes_dropped": sum(stats.bytes_dropped.values()),
                "decode_errors": st.decode_errors,
                "age_s": None
                if st.last_record_ns is None
                else round((host_ns - st.last_record_ns) / 1e9, 3),
            }
        pose = self.last_pose
        stage = self.stage
        filter_status = (
            {"running": False, **self.filter.as_dict()} if stage is None else stage.status()
        )
        filter_status["gps_age_s"] = None if pose is None else pose.gps_age_s
        return {
            "ports": ports,
            "clock": self.timebase.as_dict(host_ns),
            "filter": filter_status,
            "imu_age_s": None
            if self.last_imu_host_ns is None
            else round((host_ns - self.last_imu_host_ns) / 1e9, 3),
        }

    def close(self) -> dict[str, object]:
        """End of input: flush the framers; the summary of the run."""
        if not self.closed:
            self.closed = True
            for state in self.ports.values():
                for frame in state.framer.flush():
                    arrival = state.last_arrival_ns or 0
                    for record in _decode(state, frame):
                        self._record(state, record, arrival)
        host = max((s.last_arrival_ns or 0 for s in self.ports.values()), default=0)
        summary = self.status_dict(host)
        summary["framers"] = {n: s.framer.stats.as_dict() for n, s in self.ports.items()}
        summary["pps_edges_in"] = self.pps_edges
        return summary

    # -- internals -----------------------------------------------------------

    def _record(self, state: PortState, record: Record, first_byte_ns: int) -> None:
        kind = _KINDS.get(type(record)) or _kind_of(type(record))
        stamped = self._stamp(state, record, first_byte_ns, kind)
        state.records[kind.name] += 1
        arrival_ns = record.stamp.arrival_ns
        state.last_record_ns = arrival_ns
        for out in self.outputs:
            out.on_record(state.name, stamped)
        stage = self.stage
        if isinstance(stamped, ImuSample):
            self.last_imu_host_ns = arrival_ns
            if stage is not None:
                self._pose(stage.imu(stamped))
        elif kind.measurement and stage is not None:
            stage.measurement(cast("GpsFix | CompassReading", stamped))

    def _stamp(self, state: PortState, record: Record, first_byte_ns: int, kind: _Kind) -> Record:
        """The record with its measurement time, quality and sigma."""
        measured_host = first_byte_ns
        smoothing_sigma: float | None = None
        if isinstance(record, GpsTimeMark):
            self.timebase.time_mark(record, first_byte_ns)
        elif kind.periodic and state.periodic:
            smoother = state.smoothers.get(kind.name)
            if smoother is None:
                smoother = state.smoothers[kind.name] = PeriodicSmoother()
            measured_host, smoothing_sigma = smoother.update(first_byte_ns)
        found = self.timebase.to_utc(measured_host)
        if found is None:
            return record
        time_ns, quality, sigma = found
        # The receiver says when its fix was valid: that is the measurement time.
        if (
            isinstance(record, GpsFix)
            and record.time_utc_ns is not None
            and quality >= TimeQuality.NMEA_ONLY
            and abs(record.time_utc_ns - time_ns) < MAX_GPS_TIME_DISAGREEMENT_NS
        ):
            time_ns = record.time_utc_ns
        if smoothing_sigma is not None and sigma is not None:
            sigma = round((sigma**2 + smoothing_sigma**2) ** 0.5)
        return kind.restamp(record, Stamp(record.stamp.arrival_ns, time_ns, quality, sigma))

    def _pose(self, pose: Pose | None) -> None:
        if pose is None:
            return
        self.last_pose = pose
        for out in self.outputs:
            out.on_pose(pose)


def _decode(state: PortState, frame: Frame) -> Sequence[Record]:
    """The records of one frame; none when the decoder fails on it (counted).

    A decoder bug must not stop the vehicle: the whole frame is dropped.  A decoder
    that returns a generator is run to the end here, inside the ``try``.
    """
    try:
        records = state.decoder.decode(frame)
        return records if type(records) is tuple else list(records)
    except Exception:
        state.decode_errors += 1
        return ()


@dataclass(frozen=True, slots=True)
class _Kind:
    """How the pipeline handles records of one type: the union isinstance tests, done once."""

    name: str  # type(record).__name__: the key of the counters and smoothers
    periodic: bool  # an ImuSample or CompassReading: smoothed on "periodic" ports
    measurement: bool  # a GpsFix or CompassReading: updates the filter
    restamp: Callable[[Record, Stamp], Record]


_KINDS: dict[type, _Kind] = {}


def _kind_of(cls: type) -> _Kind:
    kind = _KINDS[cls] = _Kind(
        name=cls.__name__,
        periodic=issubclass(cls, ImuSample | CompassReading),
        measurement=issubclass(cls, GpsFix | CompassReading),
        restamp=_restamper(cls),
    )
    return kind


def _restamper(cls: type) -> Callable[[Record, Stamp], Record]:
    """``dataclasses.replace(record, stamp=stamp)`` for records of ``cls``: the record's
    values by one attrgetter into the class call (``replace`` looks the fields up on every
    call, about ten times the cost, once per IMU sample)."""
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    if len(names) < 2 or "stamp" not in names:
        return lambda record, stamp: dataclasses.replace(record, stamp=stamp)
    where = names.index("stamp")
    values_of = attrgetter(*names)
    build: Callable[..., Record] = cls

    def restamp(record: Record, stamp: Stamp) -> Record:
        values = list(values_of(record))
        values[where] = stamp
        return build(*values)

    return restamp
