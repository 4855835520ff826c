"""drivers.fastrecord: the faster constructor builds the very record the class would."""

from __future__ import annotations

import dataclasses
import pickle

import pytest

from drivers.fastrecord import fast_constructor
from drivers.records import (
    FixMode,
    GpsFix,
    GpsTimeMark,
    SatelliteInfo,
    SatelliteView,
    Stamp,
    TimeQuality,
)

STAMP = Stamp(7, time_ns=9, quality=TimeQuality.PPS_LOCKED, sigma_ns=3)
CASES: list[tuple[type, tuple[object, ...], dict[str, object]]] = [
    (Stamp, (5,), {}),
    (Stamp, (), {"arrival_ns": 5, "quality": TimeQuality.NMEA_ONLY}),
    (GpsFix, (STAMP, "nmea:GGA+RMC", 123, FixMode.FIX_3D), {"lat_rad": 0.8, "num_sats": 7}),
    (GpsFix, (STAMP, "nmea:GGA", None, FixMode.NO_FIX), {}),
    (GpsTimeMark, (STAMP, "nmea:GGA", 10**18), {}),
    (SatelliteInfo, (3, 0.5, 1.0, 40.0, True), {}),
    (SatelliteView, (STAMP, "nmea:GPGSV", (SatelliteInfo(3, None, None, None, None),)), {}),
]


@pytest.mark.parametrize(("cls", "args", "kwargs"), CASES)
def test_builds_the_same_frozen_record(
    cls: type, args: tuple[object, ...], kwargs: dict[str, object]
) -> None:
    build = fast_constructor(cls)
    assert build is not cls  # the records of the hot paths do get the fast path
    fast, plain = build(*args, **kwargs), cls(*args, **kwargs)
    assert type(fast) is cls
    assert fast == plain and hash(fast) == hash(plain) and repr(fast) == repr(plain)
    assert dataclasses.astuple(fast) == dataclasses.astuple(plain)
    assert pickle.loads(pickle.dumps(fast)) == plain
    name = dataclasses.fields(cls)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(fast, name, None)
    assert dataclasses.replace(fast, **{name: getattr(plain, name)}) == plain


def test_same_argument_errors_as_the_class() -> None:
    build = fast_constructor(GpsTimeMark)
    with pytest.raises(TypeError):
        build(STAMP)  # missing required fields
    with pytest.raises(TypeError):
        build(STAMP, "x", 1, no_such_field=1)


def test_other_classes_keep_their_own_constructor() -> None:
    @dataclasses.dataclass(frozen=True)  # no slots
    class NoSlots:
        x: int

    @dataclasses.dataclass(slots=True)  # not frozen: already fast
    class Mutable:
        x: int

    @dataclasses.dataclass(frozen=True, slots=True)
    class Checked:
        x: int

        def __post_init__(self) -> None:
            if self.x < 0:
                raise ValueError(self.x)

    for cls in (NoSlots, Mutable, Checked, int):
        assert fast_constructor(cls) is cls
