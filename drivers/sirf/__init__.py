"""SiRF binary protocol (SiRF Star II): framer, decoder, encoder, commands.

See ``docs/devices/gps.md``.
"""

from __future__ import annotations

from collections.abc import Mapping

from drivers.records import Record
from drivers.sirf.decoder import SirfDecoder
from drivers.sirf.encoder import encode as _encode
from drivers.sirf.framer import SirfFramer
from drivers.sirf.options import SirfOptions, sirf_options

__all__ = ["SirfDecoder", "SirfFramer", "SirfOptions", "encode", "make_decoder", "make_framer"]


def make_framer(options: Mapping[str, object] | None = None) -> SirfFramer:
    return SirfFramer(sirf_options(options).max_payload)


def make_decoder(options: Mapping[str, object] | None = None) -> SirfDecoder:
    return SirfDecoder(sirf_options(options))


def encode(record: Record, options: Mapping[str, object] | None = None) -> bytes:
    return _encode(record, sirf_options(options))
