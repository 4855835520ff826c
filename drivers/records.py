"""The message vocabulary every room speaks.

Conventions (see docs/ARCHITECTURE.md, "Conventions"):

* Time is integer nanoseconds.  ``arrival_ns`` is the host ``CLOCK_MONOTONIC``
  time at which the transport read the bytes of the record (the chunk that
  completed the frame).  ``time_ns`` is the measurement time on the
  GPS-locked time scale, expressed as UTC nanoseconds since the Unix epoch;
  it is ``None`` until the timebase has stamped the record.
* Units are SI: m, m/s, m/s^2, rad, rad/s, deg C for temperature, tesla-free
  raw counts for magnetometers.  Degrees and g appear only at the edges
  (wire formats, JSON for users).
* Frames: navigation frame north-east-down; body frame forward-right-down.
* A field the device did not send, or sent as invalid, is ``None``; it is
  never silently 0.0.

Records are frozen; the timebase stamps a record with
``dataclasses.replace(record, stamp=...)``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field


class TimeQuality(enum.IntEnum):
    """How a record's measurement time was obtained, worst to best."""

    NONE = 0  # not stamped yet
    FREE_RUNNING = 1  # host clock only, never locked to GPS
    NMEA_ONLY = 2  # whole seconds and phase from serial message arrival (~10-100 ms)
    PPS_HOLDOVER = 3  # PPS was locked, now lost: model extrapolated, error growing
    PPS_LOCKED = 4  # PPS edges within the last few seconds (~10-100 us)


@dataclass(frozen=True, slots=True)
class Stamp:
    """When a record's bytes arrived, and when it was measured."""

    arrival_ns: int
    time_ns: int | None = None
    quality: TimeQuality = TimeQuality.NONE
    sigma_ns: int | None = None  # 1-sigma uncertainty of time_ns


class ImuVariant(enum.StrEnum):
    """Which Crossbow packet layout a sample came from."""

    AA55 = "aa55"  # 24-byte 0xAA 0x55 packet, 16-bit checksum (VRPN RGA300CA)
    DMU_SCALED = "dmu-scaled"  # 18-byte 0xFF scaled-sensor packet, mod-256 checksum
    EXTERNAL = "external"  # imported from another logger (CSV datasets)
    SIMULATED = "simulated"


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One IMU measurement in the sensor's own axes (mounting applied in fusion).

    Rates in rad/s, specific force in m/s^2, angles in rad.  Axes the device
    does not measure are ``None`` (the RGA300CA has a yaw-rate gyro only).
    """

    stamp: Stamp
    variant: ImuVariant
    gyro_x: float | None = None
    gyro_y: float | None = None
    gyro_z: float | None = None
    accel_x: float | None = None
    accel_y: float | None = None
    accel_z: float | None = None
    roll: float | None = None  # device-computed attitude, where the packet carries it
    pitch: float | None = None
    temperature_c: float | None = None
    timer_raw: int | None = None  # device timer field as sent (16-bit)
    timer_ticks: int | None = None  # unwrapped timer, ticks since the first packet
    status: int | None = None
    part_number: int | None = None


class FixMode(enum.IntEnum):
    """As gpsd's TPV ``mode``."""

    NO_FIX = 1
    FIX_2D = 2
    FIX_3D = 3


@dataclass(frozen=True, slots=True)
class GpsFix:
    """A navigation solution of one receiver epoch.

    ``time_utc_ns`` is the receiver's own UTC time of the fix (not the
    arrival time).  Velocities are in the local NED frame.
    """

    stamp: Stamp
    source: str  # e.g. "nmea:GGA+RMC", "sirf:41", "import:rtk"
    time_utc_ns: int | None
    fix_mode: FixMode
    lat_rad: float | None = None
    lon_rad: float | None = None
    alt_m: float | None = None  # above mean sea level where known, else ellipsoidal
    speed_mps: float | None = None  # over ground
    track_rad: float | None = None  # course over ground, from true north
    vel_n: float | None = None
    vel_e: float | None = None
    vel_d: float | None = None
    num_sats: int | None = None
    hdop: float | None = None
    pdop: float | None = None
    sigma_n_m: float | None = None  # 1-sigma position error where the source states it
    sigma_e_m: float | None = None
    sigma_vel_mps: float | None = None
    gps_week: int | None = None  # full (rollover-resolved) GPS week
    gps_tow_s: float | None = None


@dataclass(frozen=True, slots=True)
class SatelliteInfo:
    prn: int
    elevation_rad: float | None
    azimuth_rad: float | None
    snr_dbhz: float | None
    used: bool | None


@dataclass(frozen=True, slots=True)
class SatelliteView:
    """Satellites in view (NMEA GSV cycle, SiRF MID 4)."""

    stamp: Stamp
    source: str
    satellites: tuple[SatelliteInfo, ...]


@dataclass(frozen=True, slots=True)
class GpsTimeMark:
    """A receiver statement of time: which whole second a PPS edge belongs to.

    From NMEA ZDA/RMC/GGA (UTC of the message's epoch) or SiRF MID 52 (time of
    the next/last PPS) and MID 41/7 (epoch time).  ``pps_aligned`` is True when
    the receiver states the time of a PPS edge, False for epoch times that
    only sit near one.
    """

    stamp: Stamp
    source: str
    utc_ns: int  # UTC time, ns since the Unix epoch
    gps_week: int | None = None
    gps_tow_s: float | None = None
    leap_seconds: int | None = None  # GPS - UTC, when the receiver says it
    pps_aligned: bool = False


@dataclass(frozen=True, slots=True)
class ClockStatus:
    """Receiver clock bias and drift (SiRF MID 7)."""

    stamp: Stamp
    gps_week: int
    gps_tow_s: float
    svs_used: int
    drift_hz: float
    bias_ns: float
    estimated_gps_time_ms: int


@dataclass(frozen=True, slots=True)
class CompassReading:
    """Magnetic heading and tilt (HMR3300 heading mode). Declination not applied."""

    stamp: Stamp
    heading_rad: float | None  # magnetic heading, from magnetic north, clockwise
    pitch_rad: float | None
    roll_rad: float | None


@dataclass(frozen=True, slots=True)
class MagneticField:
    """Magnetometer counts (HMR3300 ``*M`` mode), user offsets applied by the device."""

    stamp: Stamp
    x: int
    y: int
    z: int


@dataclass(frozen=True, slots=True)
class DeviceReply:
    """A command reply or identity line (version, serial number, ``#I``, ``H``)."""

    stamp: Stamp
    device: str  # protocol name, e.g. "rga300ca"
    kind: str  # e.g. "ping", "serial", "version", "invalid-command", "banner"
    text: str = ""
    value: int | None = None


@dataclass(frozen=True, slots=True)
class PpsEdge:
    """One assert edge of the PPS line.

    ``host_ns`` is on the host ``CLOCK_MONOTONIC`` scale (kernel PPS stamps
    in ``CLOCK_REALTIME``; the PPS source converts).  ``sequence`` is the
    source's assert counter: a gap means missed edges.
    """

    host_ns: int
    sequence: int
    source: str  # "kernel:/dev/pps0", "dcd:/dev/ttyUSB0", "sim"
    realtime_ns: int | None = None  # the kernel's CLOCK_REALTIME stamp, as fetched


@dataclass(frozen=True, slots=True)
class ClockState:
    """The timebase's model from host monotonic time to GPS-locked UTC.

    ``utc_ns = epoch_utc_ns + (host_ns - epoch_host_ns) * (1 + rate_ppb * 1e-9)``.
    """

    host_ns: int  # when this state was computed (host monotonic)
    epoch_host_ns: int
    epoch_utc_ns: int
    rate_ppb: float  # GPS seconds per host second, minus 1, in ppb (negative: host runs fast)
    quality: TimeQuality
    sigma_ns: int | None
    pps_edges: int  # edges accepted so far
    pps_rejected: int
    last_pps_host_ns: int | None
    leap_seconds: int


@dataclass(frozen=True, slots=True)
class TruthState:
    """Reference trajectory (simulator truth, or RTK for real drives)."""

    time_ns: int  # UTC ns
    lat_rad: float
    lon_rad: float
    alt_m: float | None = None
    vel_n: float | None = None
    vel_e: float | None = None
    heading_rad: float | None = None
    source: str = "sim"


@dataclass(frozen=True, slots=True)
class RawChunk:
    """Bytes exactly as one read() returned them from a port."""

    port: str
    arrival_ns: int
    data: bytes = field(repr=False)


Record = (
    ImuSample
    | GpsFix
    | SatelliteView
    | GpsTimeMark
    | ClockStatus
    | CompassReading
    | MagneticField
    | DeviceReply
)
"""Anything a decoder yields."""
