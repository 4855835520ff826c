"""The framer contract for SiRF binary: MIDs 2, 4, 7, 41 and 52, and NMEA+SiRF mixed (gps)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hypothesis import strategies as st

from drivers import registry
from drivers.records import ClockStatus, GpsFix, GpsTimeMark, SatelliteView
from tests.drivers.contract import FramerContract, ProtocolCase
from tests.drivers.gps_strategies import (
    SIRF_T_MAX_S,
    SIRF_T_MIN_S,
    clock_statuses,
    gps_fixes,
    same_clock,
    same_fix,
    same_mid2_fix,
    same_record,
    same_sirf_view,
    same_time_mark,
    same_view,
    sirf_views,
    time_marks,
)

MID41_SAME = same_fix(
    tol_deg=0.5e-7 + 1e-12,
    tol_speed=0.005 + 1e-9,
    tol_track_deg=0.005 + 1e-9,
    tol_alt=0.005 + 1e-9,
    tol_dop=0.1 + 1e-9,
)
SIRF_TIMES: dict[str, Any] = {"t_min_s": SIRF_T_MIN_S, "t_max_s": SIRF_T_MAX_S}
BINARY: dict[str, Any] = {"binary": True, "with_pdop": False, **SIRF_TIMES}
OTHER_RECORDS = st.one_of(sirf_views(), clock_statuses, time_marks(1_000_000_000, **SIRF_TIMES))
OTHER_SAME: dict[type, Callable[[Any, Any], bool]] = {
    SatelliteView: same_sirf_view,
    ClockStatus: same_clock,
    GpsTimeMark: same_time_mark,
}


class TestSirfMid2Contract(FramerContract):
    case = ProtocolCase(
        "sirf",
        records=st.one_of(gps_fixes(**BINARY), OTHER_RECORDS),
        same=same_record({GpsFix: same_mid2_fix, **OTHER_SAME}),
        options={"leap_seconds": 18},
    )


class TestSirfMid41Contract(FramerContract):
    case = ProtocolCase(
        "sirf",
        records=st.one_of(gps_fixes(dop_step=0.2, **BINARY), OTHER_RECORDS),
        same=same_record({GpsFix: MID41_SAME, **OTHER_SAME}),
        options={"fix_from": "mid41", "leap_seconds": 18},
    )


class TestGpsMixedAsSirfContract(FramerContract):
    case = ProtocolCase(
        "gps",
        records=st.one_of(gps_fixes(**BINARY), OTHER_RECORDS),
        same=same_record({GpsFix: same_mid2_fix, **OTHER_SAME}),
        options={"encode_as": "sirf", "leap_seconds": 18},
    )


MIXED_OPTIONS = {"leap_seconds": 18, "fix_sentences": ["ZDA", "GGA", "GSA", "RMC"]}


def _mixed_encoder(record: object) -> bytes:
    """NMEA or SiRF per record, deterministically, so streams interleave both."""
    if isinstance(record, GpsFix):
        as_sirf = ((record.time_utc_ns or 0) // 10_000_000) % 2 == 1
    elif isinstance(record, SatelliteView):
        as_sirf = len(record.satellites) % 2 == 1
    elif isinstance(record, GpsTimeMark):
        as_sirf = (record.utc_ns // 1_000_000_000) % 2 == 1
    else:
        as_sirf = True  # ClockStatus exists only in SiRF
    options = {**MIXED_OPTIONS, "encode_as": "sirf" if as_sirf else "nmea"}
    return registry.encode("gps", record, options)  # type: ignore[arg-type]


class TestGpsMixedContract(FramerContract):
    case = ProtocolCase(
        "gps",
        records=st.one_of(gps_fixes(**BINARY), OTHER_RECORDS),
        same=same_record(
            {
                GpsFix: same_mid2_fix,
                SatelliteView: same_view,
                ClockStatus: same_clock,
                GpsTimeMark: same_time_mark,
            }
        ),
        options=MIXED_OPTIONS,
        encoder=_mixed_encoder,
        trailer={"nmea": 2, "sirf": 0},
        max_records=8,
    )
