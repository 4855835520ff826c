"""The framer contract for NMEA: default sentence set, and the full set with ZDA and VTG."""

from __future__ import annotations

from hypothesis import strategies as st

from drivers.nmea.spec import KNOTS_TO_MPS
from tests.drivers.contract import FramerContract, ProtocolCase
from tests.drivers.gps_strategies import (
    nmea_fixes,
    same_fix,
    same_time_mark,
    same_view,
    satellite_views,
    time_marks,
)

# ddmm.mmmm: half a unit of the 4th decimal of a minute, in degrees
_same_fix = same_fix(
    tol_deg=0.5e-4 / 60 + 1e-9,
    tol_speed=0.0005 * KNOTS_TO_MPS + 1e-9,
    tol_track_deg=0.005 + 1e-9,
    tol_alt=0.05 + 1e-9,
    tol_dop=0.05 + 1e-9,
)


def _same(got: object, want: object) -> bool:
    for strategy_same in (_same_fix, same_view, same_time_mark):
        try:
            if strategy_same(got, want):  # type: ignore[arg-type]
                return True
        except AttributeError:
            continue
    return False


class TestNmeaContract(FramerContract):
    case = ProtocolCase(
        "nmea",
        records=st.one_of(
            nmea_fixes(with_time_when_no_fix=False), satellite_views(), time_marks(10_000_000)
        ),
        same=_same,
        trailer=2,
    )


class TestNmeaFullCycleContract(FramerContract):
    case = ProtocolCase(
        "nmea",
        records=nmea_fixes(with_time_when_no_fix=True),
        same=_same,
        options={"fix_sentences": ["ZDA", "GGA", "GSA", "RMC", "VTG", "GLL"], "minute_decimals": 4},
        trailer=2,
    )
