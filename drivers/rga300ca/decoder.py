"""RGA300CA frames -> ImuSample (SI units) and DeviceReply records.

Conversions (``spec.py``), with D the configured divisor:
angle ``raw x 180 / D`` deg -> rad; rate ``raw x 1.5 AR / D`` deg/s -> rad/s;
acceleration ``raw x 1.5 GR / D`` g -> m/s^2 (configured g); temperature
``((raw x 5 / 4096) - 1.375) x 44.44`` deg C.  The 16-bit timer is passed
on raw and unwrapped (ticks since the first packet, in the configured
counting direction).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from drivers.base import Frame
from drivers.records import DeviceReply, ImuSample, ImuVariant, Record, Stamp
from drivers.rga300ca import spec
from drivers.rga300ca.options import Rga300caOptions

_REPLY_KINDS = frozenset(spec.SINGLE_BYTE_REPLIES.values()) | {"serial", "version"}

# The per-variant decoders below are written out for speed (>= 200k packets/s);
# they unpack the fields in exactly the order of the spec tables:
_AA55_ORDER: tuple[str, ...] = ("roll", "pitch", "gyro_z", "accel_x", "accel_y", "accel_z")
_AA55_ORDER += ("timer_raw", "temperature_c", "part_number", "status")
_DMU_ORDER: tuple[str, ...] = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")
_DMU_ORDER += ("temperature_c", "timer_raw")
if tuple(f.name for f in spec.AA55.fields) != _AA55_ORDER:
    raise AssertionError("decoder out of step with spec.AA55")
if tuple(f.name for f in spec.DMU_SCALED.fields) != _DMU_ORDER:
    raise AssertionError("decoder out of step with spec.DMU_SCALED")
_AA55_BODY = spec.AA55.body
_DMU_BODY = spec.DMU_SCALED.body
_AA55 = ImuVariant.AA55
_DMU = ImuVariant.DMU_SCALED
_TIMER_MASK = spec.TIMER_MODULUS - 1


def linear_scales(options: Rga300caOptions) -> dict[str, tuple[float, float]]:
    """Field kind -> (scale, offset): physical SI value = raw x scale + offset."""
    d = options.divisor
    temp_scale = spec.TEMPERATURE_DEGC_PER_V / spec.TEMPERATURE_COUNTS_PER_VOLT
    return {
        "angle": (math.radians(180.0 / d), 0.0),
        "rate": (math.radians(spec.FULL_SCALE_FACTOR * options.rate_range_dps / d), 0.0),
        "accel": (spec.FULL_SCALE_FACTOR * options.g_range / d * options.gravity_mps2, 0.0),
        "temperature": (temp_scale, -spec.TEMPERATURE_OFFSET_V * spec.TEMPERATURE_DEGC_PER_V),
    }


class Rga300caDecoder:
    def __init__(self, options: Rga300caOptions) -> None:
        scales = linear_scales(options)
        self._angle = scales["angle"][0]
        self._rate = scales["rate"][0]
        self._accel = scales["accel"][0]
        self._temp_scale, self._temp_offset = scales["temperature"]
        self._timer_down = options.timer_direction == "down"
        self._timer_last: int | None = None
        self._timer_arrival_ns = 0
        self._timer_ticks = 0
        self._wrap_tick_ns = options.timer_tick_ns if options.timer_wraps_from_arrival else 0.0
        # records of one chunk share their (immutable) Stamp
        self._stamp = Stamp(0)

    def decode(self, frame: Frame) -> Iterable[Record]:
        kind = frame.kind
        if kind == "aa55":
            return (self._aa55(frame),)
        if kind == "dmu-scaled":
            return (self._dmu(frame),)
        if kind in _REPLY_KINDS:
            return (self._reply(frame),)
        return ()

    def _stamp_of(self, frame: Frame) -> Stamp:
        stamp = self._stamp
        if stamp.arrival_ns != frame.arrival_ns:
            stamp = self._stamp = Stamp(frame.arrival_ns)
        return stamp

    def _aa55(self, frame: Frame) -> ImuSample:
        roll, pitch, yaw, ax, ay, az, timer, temp, part, status = _AA55_BODY.unpack_from(
            frame.data, 2
        )
        angle, accel = self._angle, self._accel
        return ImuSample(
            self._stamp_of(frame),
            _AA55,
            None,
            None,
            yaw * self._rate,
            ax * accel,
            ay * accel,
            az * accel,
            roll * angle,
            pitch * angle,
            temp * self._temp_scale + self._temp_offset,
            timer,
            self._unwrap(timer, frame.arrival_ns),
            status,
            part,
        )

    def _dmu(self, frame: Frame) -> ImuSample:
        gx, gy, gz, ax, ay, az, temp, timer = _DMU_BODY.unpack_from(frame.data, 1)
        rate, accel = self._rate, self._accel
        return ImuSample(
            self._stamp_of(frame),
            _DMU,
            gx * rate,
            gy * rate,
            gz * rate,
            ax * accel,
            ay * accel,
            az * accel,
            None,
            None,
            temp * self._temp_scale + self._temp_offset,
            timer,
            self._unwrap(timer, frame.arrival_ns),
        )

    def _unwrap(self, raw: int, arrival_ns: int) -> int:
        """Ticks since the first packet; a 16-bit step, plus whole wraps if so configured."""
        last = self._timer_last
        if last is not None:
            step = ((last - raw) if self._timer_down else (raw - last)) & _TIMER_MASK
            if self._wrap_tick_ns and arrival_ns and self._timer_arrival_ns:
                # wraps the host clock says went by unseen (lost packets, slow polling)
                elapsed = (arrival_ns - self._timer_arrival_ns) / self._wrap_tick_ns
                wraps = round((elapsed - step) / spec.TIMER_MODULUS)
                step += max(0, wraps) * spec.TIMER_MODULUS
            self._timer_ticks += step
        self._timer_last = raw
        self._timer_arrival_ns = arrival_ns
        return self._timer_ticks

    def _reply(self, frame: Frame) -> DeviceReply:
        stamp = Stamp(frame.arrival_ns)
        data = frame.data
        if frame.kind == "serial":
            (serial,) = spec.SERIAL_REPLY.body.unpack_from(data, 1)
            return DeviceReply(stamp, "rga300ca", "serial", str(serial), serial)
        if frame.kind == "version":
            text = data[1 if data[0] == spec.VERSION_PREFIX else 0 : -1].decode("ascii")
            return DeviceReply(stamp, "rga300ca", "version", text)
        return DeviceReply(stamp, "rga300ca", frame.kind, data.decode("ascii"))
