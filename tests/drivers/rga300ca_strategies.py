"""Hypothesis strategies for RGA300CA device replies (the driver tests and the contract)."""

from __future__ import annotations

from hypothesis import strategies as st

from drivers.records import DeviceReply, Stamp
from drivers.rga300ca.framer import not_version_like

# Every reply the unit sends: the one-letter acknowledgements, a serial number (never
# one whose bytes read as version text) and a '$'-terminated version string.
reply_records = st.one_of(
    st.sampled_from([("ping", "H"), ("bias-zeroed", "Z"), ("scaled-mode", "C")]).map(
        lambda kt: DeviceReply(Stamp(0), "rga300ca", kt[0], kt[1])
    ),
    st.integers(0, 2**32 - 1)
    .filter(not_version_like)
    .map(lambda v: DeviceReply(Stamp(0), "rga300ca", "serial", str(v), v)),
    st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7E, exclude_characters="$"))
    .filter(bool)
    .map(lambda t: DeviceReply(Stamp(0), "rga300ca", "version", t[:80])),
)
