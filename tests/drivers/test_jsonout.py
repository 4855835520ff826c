"""record_to_json: the user-facing JSON of every record type (degrees and ISO 8601 UTC)."""

from __future__ import annotations

import dataclasses
import json
import math
import typing

from drivers import records as r
from drivers.jsonout import record_to_json

STAMP = r.Stamp(arrival_ns=5, time_ns=1_554_595_425_030_000_000, quality=r.TimeQuality.PPS_LOCKED)


def test_gps_fix_has_the_gpsd_like_keys() -> None:
    fix = r.GpsFix(
        STAMP, "nmea:GGA+RMC", 1_554_595_425_030_000_000, r.FixMode.FIX_3D,
        lat_rad=math.radians(48.149988333), lon_rad=math.radians(-11.5), alt_m=460.0,
        speed_mps=0.051, track_rad=math.radians(359.5),
    )  # fmt: skip
    out = record_to_json(fix)
    assert out["class"] == "GpsFix"
    assert out["time_utc"] == "2019-04-07T00:03:45.030Z"
    assert out["fix_mode"] == 3
    assert abs(out["lat_deg"] - 48.149988333) < 1e-12 and abs(out["lon_deg"] + 11.5) < 1e-12
    assert out["speed_mps"] == 0.051 and abs(out["track_deg"] - 359.5) < 1e-9
    assert out["arrival_ns"] == 5 and out["quality"] == "PPS_LOCKED"
    assert out["time"] == "2019-04-07T00:03:45.030Z"
    assert "lat_rad" not in out and out["vel_n"] is None
    json.dumps(out, allow_nan=False)


def test_sub_millisecond_times_keep_their_digits() -> None:
    mark = r.GpsTimeMark(r.Stamp(0), "sirf:52", 1_000_000_000_123_456_789)
    assert record_to_json(mark)["utc"] == "2001-09-09T01:46:40.123456789Z"


def _example(cls: type) -> object:
    """An instance of a record dataclass with every field filled."""
    hints = typing.get_type_hints(cls)
    values: dict[str, object] = {}
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        t = hint if typing.get_origin(hint) is tuple or not args else args[0]
        if t is r.Stamp:
            values[f.name] = STAMP
        elif isinstance(t, type) and issubclass(t, r.FixMode):
            values[f.name] = r.FixMode.FIX_2D
        elif isinstance(t, type) and issubclass(t, r.TimeQuality):
            values[f.name] = r.TimeQuality.NMEA_ONLY
        elif isinstance(t, type) and issubclass(t, r.ImuVariant):
            values[f.name] = r.ImuVariant.AA55
        elif t is bool:
            values[f.name] = True
        elif t is int:
            values[f.name] = 1_500_000_000_000_000_000
        elif t is float:
            values[f.name] = 0.5
        elif t is str:
            values[f.name] = "x"
        elif t is bytes:
            values[f.name] = b"\x01\xff"
        elif typing.get_origin(t) is tuple:
            values[f.name] = (r.SatelliteInfo(7, 0.5, 1.0, 40.0, True),)
        else:
            raise AssertionError(f"{cls.__name__}.{f.name}: add {t} to this test")
    return cls(**values)


def test_every_record_type_converts_with_degrees_at_the_edge() -> None:
    classes = [
        obj for obj in vars(r).values()
        if isinstance(obj, type) and dataclasses.is_dataclass(obj) and obj.__module__ == r.__name__
    ]  # fmt: skip
    assert {c.__name__ for c in classes} >= {
        "ImuSample", "GpsFix", "SatelliteView", "GpsTimeMark", "ClockStatus", "CompassReading",
        "MagneticField", "DeviceReply", "PpsEdge", "ClockState", "TruthState", "RawChunk",
    }  # fmt: skip
    for cls in classes:
        out = record_to_json(_example(cls))
        text = json.dumps(out, allow_nan=False)
        assert out["class"] == cls.__name__
        assert "_rad" not in text, cls.__name__
        for f in dataclasses.fields(cls):
            if f.name.endswith("_rad"):
                assert out[f.name[:-4] + "_deg"] == math.degrees(0.5)
    imu = record_to_json(_example(r.ImuSample))
    assert imu["gyro_z_dps"] == math.degrees(0.5) and imu["roll_deg"] == math.degrees(0.5)
    assert imu["variant"] == "aa55" and imu["accel_x"] == 0.5
    compass = record_to_json(_example(r.CompassReading))
    assert compass["heading_deg"] == math.degrees(0.5)
    sky = record_to_json(_example(r.SatelliteView))
    assert sky["satellites"][0]["elevation_deg"] == math.degrees(0.5)
    assert record_to_json(_example(r.RawChunk))["data"] == "01ff"
