"""The directly serialized Foxglove views are byte for byte the protobuf objects' bytes
(tests/recorder/views_reference.py builds the objects)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from hypothesis import example, given, settings
from hypothesis import strategies as st

from drivers.records import FixMode, GpsFix, Stamp, TimeQuality, TruthState
from fusion.pose import Integrity, Pose
from recorder import views
from tests.recorder import views_reference

# every double protobuf may meet: zeros of both signs, NaN, infinities, subnormals
_floats = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)
_small = st.one_of(st.sampled_from([0.0, -0.0, 1.0, -1.5, 1e200, math.inf]), _floats)
_optional = st.one_of(st.none(), _small)
# UTC ns: around now, 0, negative, and past the int64 seconds a Timestamp can hold
_time_ns = st.one_of(
    st.integers(1_600_000_000 * 10**9, 1_900_000_000 * 10**9),
    st.sampled_from([0, 1, 999_999_999, 10**9, -1, -(10**9), 2**63 * 10**9, -(2**63) * 10**9 - 1]),
    st.integers(-(2**72) * 10**9, 2**72 * 10**9),
)
_SETTINGS = settings(max_examples=300, deadline=None)


def _outcome(make: Callable[[], Any]) -> Any:
    """The value, or the error's type and text (both ways must fail alike)."""
    try:
        return make()
    except Exception as exc:
        return type(exc), str(exc)


def _pose(time_ns: int, values: list[float], integrity: Integrity = Integrity.OK) -> Pose:
    lat, lon, north, east, heading, sigma_n, sigma_e = values
    return Pose(
        time_ns=time_ns,
        lat_rad=lat,
        lon_rad=lon,
        north_m=north,
        east_m=east,
        vel_n=1.0,
        vel_e=2.0,
        heading_rad=heading,
        sigma_north_m=sigma_n,
        sigma_east_m=sigma_e,
        sigma_vel_n=0.1,
        sigma_vel_e=0.1,
        sigma_heading_rad=0.01,
        model_set="default",
        gps_age_s=None,
        time_quality=TimeQuality.NONE,
        origin_lat_rad=0.0,
        origin_lon_rad=0.0,
        integrity=integrity,
    )


_OUT_OF_RANGE_NS = 2**63 * 10**9  # its Timestamp seconds overflow int64


@_SETTINGS
@given(
    time_ns=_time_ns,
    values=st.lists(_small, min_size=7, max_size=7),
    integrity=st.sampled_from(Integrity),
)
@example(
    time_ns=_OUT_OF_RANGE_NS, values=[1.0] * 5 + [1e200] * 2, integrity=Integrity.OK
)  # which error first
def test_pose_views(time_ns: int, values: list[float], integrity: Integrity) -> None:
    pose = _pose(time_ns, values, integrity)
    expected = _outcome(lambda: views_reference.pose_location(pose).SerializeToString())
    assert _outcome(lambda: views.pose_location_bytes(pose)) == expected
    expected = _outcome(
        lambda: (
            views_reference.pose_in_frame(pose).SerializeToString(),
            views_reference.frame_transform(pose).SerializeToString(),
        )
    )
    assert _outcome(lambda: views.pose_frame_bytes(pose)) == expected


@_SETTINGS
@given(
    time_ns=_time_ns,
    lat=_small,
    lon=_small,
    alt=_optional,
    heading=_optional,
)
def test_truth_location(
    time_ns: int, lat: float, lon: float, alt: float | None, heading: float | None
) -> None:
    truth = TruthState(time_ns, lat, lon, alt_m=alt, heading_rad=heading)
    expected = _outcome(lambda: views_reference.truth_location(truth).SerializeToString())
    assert _outcome(lambda: views.truth_location_bytes(truth)) == expected


@_SETTINGS
@given(
    time_ns=_time_ns,
    lat=_optional,
    lon=_optional,
    alt=_optional,
    sigma_e=_optional,
    sigma_n=_optional,
    frame_id=st.one_of(st.sampled_from(["", "gps", "g" * 200, "\udc80"]), st.text()),
)
@example(
    time_ns=_OUT_OF_RANGE_NS,
    lat=1.0,
    lon=1.0,
    alt=None,
    sigma_e=1e200,
    sigma_n=1e200,
    frame_id="\udc80",
)
def test_gps_location(
    *,
    time_ns: int,
    lat: float | None,
    lon: float | None,
    alt: float | None,
    sigma_e: float | None,
    sigma_n: float | None,
    frame_id: str,
) -> None:
    fix = GpsFix(
        Stamp(0),
        "test",
        None,
        FixMode.FIX_3D,
        lat_rad=lat,
        lon_rad=lon,
        alt_m=alt,
        sigma_e_m=sigma_e,
        sigma_n_m=sigma_n,
    )

    def reference() -> bytes | None:
        msg = views_reference.gps_location(fix, time_ns, frame_id)
        return None if msg is None else msg.SerializeToString()

    assert _outcome(lambda: views.gps_location_bytes(fix, time_ns, frame_id)) == _outcome(reference)
