"""One recording made ready for evaluation: time-stamped measurements and the truth.

The recorded decoded channels are what the daemon's filter got in the
vehicle (or the simulator's pipeline, filter off, wrote); a recording without
them, or on request, is decoded and time-stamped again from its raw device
bytes by the daemon's own pipeline, filter off, exactly as in the vehicle.
The filter settings come with the drive: its recorded config (or the one
given), because things like the magnetic declination and the IMU mounting
belong to the vehicle and the place.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from daemon.config import Config
from daemon.pipeline import Pipeline, load_sensor_model
from drivers.records import (
    CompassReading,
    GpsFix,
    ImuSample,
    PpsEdge,
    RawChunk,
    TruthState,
)
from fusion.config import FilterConfig
from fusion.sensor_model import SensorModel
from replay import source
from replay.metrics import Track, fix_track, truth_track
from replay.runner import PoseCollector, recording_config

Measurement = ImuSample | GpsFix | CompassReading


@dataclass(frozen=True, slots=True)
class DriveData:
    name: str
    records: list[Measurement]  # in the order the filter stage takes them
    truth: Track
    gps: Track  # every GPS fix with a position (for the trajectory plots)
    filter_config: FilterConfig
    sensor_model: SensorModel
    mode: str  # "raw" (decoded by the pipeline here) or "decoded" (as recorded)

    @property
    def imu_samples(self) -> int:
        return sum(isinstance(r, ImuSample) for r in self.records)


def load_drive(
    path: Path,
    config_path: Path | None = None,
    sensor_model: SensorModel | None = None,
    *,
    from_raw: bool = False,
) -> DriveData:
    """The drive's measurements and truth.

    By default the recorded decoded channels are used (what the daemon's
    filter got); a recording without them, or ``from_raw``, is decoded and
    stamped again from its raw bytes through the pipeline.
    """
    config = recording_config(path, config_path)
    ports = list(config.devices) or None  # None: every port's channels
    records: list[Measurement] = []
    truth: list[TruthState] = []
    mode = "decoded"
    if not from_raw:
        for event in source.events(path, decoded=True, ports=ports):
            if isinstance(event.item, TruthState):
                truth.append(event.item)
            elif isinstance(event.item, ImuSample | GpsFix | CompassReading):
                records.append(event.item)
    if from_raw or not records:
        raw: list[RawChunk | PpsEdge] = []
        truth = []
        for event in source.events(path, decoded=False, ports=ports):
            if isinstance(event.item, TruthState):
                truth.append(event.item)
            elif isinstance(event.item, RawChunk | PpsEdge):
                raw.append(event.item)
        if not any(isinstance(item, RawChunk) for item in raw):
            what = "raw device channels" if from_raw else "IMU, GPS or compass records"
            hint = " (an imported drive has only decoded channels: drop --raw)" if from_raw else ""
            raise ValueError(f"{path}: no {what} to evaluate{hint}")
        records, mode = stamp_raw(raw, config), "raw"
    # which records the filter can use (their time) is the filter stage's business
    truth.sort(key=lambda t: t.time_ns)
    fixes = [
        r
        for r in records
        if isinstance(r, GpsFix) and r.lat_rad is not None and r.stamp.time_ns is not None
    ]
    model = sensor_model or load_sensor_model(config.daemon.sensor_model)
    return DriveData(
        name=path.stem,
        records=records,
        truth=truth_track(truth),
        gps=fix_track(fixes),
        filter_config=config.filter,
        sensor_model=model,
        mode=mode,
    )


def stamp_raw(raw: list[RawChunk | PpsEdge], config: Config) -> list[Measurement]:
    """Raw chunks and PPS edges -> the measurements the daemon's filter would get."""
    no_filter = dataclasses.replace(
        config, daemon=dataclasses.replace(config.daemon, run_filter=False)
    )
    collector = PoseCollector(keep_records=True)
    pipeline = Pipeline(no_filter, [collector])
    for item in raw:
        if isinstance(item, RawChunk):
            pipeline.feed(item.port, item.arrival_ns, item.data)
        else:
            pipeline.pps(item)
    pipeline.close()
    return [r for _, r in collector.records if isinstance(r, ImuSample | GpsFix | CompassReading)]
