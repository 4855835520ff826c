"""The framer contract for NMEA: default sentence set, and the full set with ZDA, VTG and GLL."""

from __future__ import annotations

from hypothesis import strategies as st

from drivers.nmea.spec import KNOTS_TO_MPS
from drivers.records import GpsFix, GpsTimeMark, SatelliteView
from tests.drivers.contract import FramerContract, ProtocolCase
from tests.drivers.gps_strategies import (
    nmea_fixes,
    same_fix,
    same_record,
    same_time_mark,
    same_view,
    satellite_views,
    time_marks,
)

# ddmm.mmmm: half a unit of the 4th decimal of a minute, in degrees
NMEA_SAME = same_record(
    {
        GpsFix: same_fix(
            tol_deg=0.5e-4 / 60 + 1e-9,
            tol_speed=0.0005 * KNOTS_TO_MPS + 1e-9,
            tol_track_deg=0.005 + 1e-9,
            tol_alt=0.05 + 1e-9,
            tol_dop=0.05 + 1e-9,
        ),
        SatelliteView: same_view,
        GpsTimeMark: same_time_mark,
    }
)


class TestNmeaContract(FramerContract):
    case = ProtocolCase(
        "nmea",
        records=st.one_of(
            nmea_fixes(with_time_when_no_fix=False), satellite_views(), time_marks(10_000_000)
        ),
        same=NMEA_SAME,
        trailer=2,
    )


class TestNmeaFullCycleContract(FramerContract):
    case = ProtocolCase(
        "nmea",
        records=nmea_fixes(with_time_when_no_fix=True),
        same=NMEA_SAME,
        options={"fix_sentences": ["ZDA", "GGA", "GSA", "RMC", "VTG", "GLL"]},
        trailer=2,
    )
