"""The shared framer contract (tests/drivers/contract.py) for the HMR3300 line protocol."""

from __future__ import annotations

import math

from hypothesis import strategies as st

from drivers.records import CompassReading, DeviceReply, MagneticField, Record, Stamp
from tests.drivers.contract import FramerContract, ProtocolCase

HALF_TENTH = math.radians(0.05) * 1.0001

readings = st.builds(
    CompassReading,
    stamp=st.just(Stamp(0)),
    heading_rad=st.floats(0.0, math.radians(359.9)),
    pitch_rad=st.floats(math.radians(-60), math.radians(60)),
    roll_rad=st.floats(math.radians(-60), math.radians(60)),
)
fields = st.builds(
    MagneticField,
    stamp=st.just(Stamp(0)),
    x=st.integers(-32768, 32767),
    y=st.integers(-32768, 32767),
    z=st.integers(-32768, 32767),
)
replies = st.sampled_from(
    [
        DeviceReply(Stamp(0), "hmr3300", "invalid-command", "#I"),
        DeviceReply(Stamp(0), "hmr3300", "banner", "HMR3300 Rev 1.6"),
    ]
)

# The format has no start marker: junk that ends in a digit, '.', '+' or '-' glues onto
# the first number of the next line and cannot be told from it (documented limit).
garbage = st.binary(min_size=1, max_size=48).filter(lambda b: b[-1:] not in b"0123456789.+-")


def _angle_close(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    d = (a - b + math.pi) % (2 * math.pi) - math.pi
    return abs(d) <= HALF_TENTH


def same(got: Record, want: Record) -> bool:
    if isinstance(want, CompassReading) and isinstance(got, CompassReading):
        return (
            _angle_close(got.heading_rad, want.heading_rad)
            and _angle_close(got.pitch_rad, want.pitch_rad)
            and _angle_close(got.roll_rad, want.roll_rad)
        )
    if isinstance(want, MagneticField) and isinstance(got, MagneticField):
        return (got.x, got.y, got.z) == (want.x, want.y, want.z)
    if isinstance(want, DeviceReply) and isinstance(got, DeviceReply):
        return (got.device, got.kind, got.text) == (want.device, want.kind, want.text)
    return False


class TestHmr3300Contract(FramerContract):
    case = ProtocolCase(
        "hmr3300",
        records=st.one_of(readings, fields, replies),
        same=same,
        trailer=2,
        garbage=garbage,
    )


class TestHmr3300RollPitchOrderContract(FramerContract):
    case = ProtocolCase(
        "hmr3300",
        records=readings,
        same=same,
        trailer=2,
        garbage=garbage,
        options={"field_order": ["heading", "roll", "pitch"]},
    )
