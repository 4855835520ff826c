"""NMEA-0183 (SiRF Star II in NMEA mode): framer, decoder, encoder, commands.

See ``docs/devices/gps.md`` for the wire format and the options.
"""

from __future__ import annotations

from collections.abc import Mapping

from drivers.nmea.decoder import NmeaDecoder
from drivers.nmea.encoder import encode as _encode
from drivers.nmea.framer import NmeaFramer
from drivers.nmea.options import NmeaOptions, nmea_options
from drivers.records import Record

__all__ = ["NmeaDecoder", "NmeaFramer", "NmeaOptions", "encode", "make_decoder", "make_framer"]


def make_framer(options: Mapping[str, object] | None = None) -> NmeaFramer:
    return NmeaFramer(nmea_options(options).max_sentence_bytes)


def make_decoder(options: Mapping[str, object] | None = None) -> NmeaDecoder:
    return NmeaDecoder(nmea_options(options).reference_date)


def encode(record: Record, options: Mapping[str, object] | None = None) -> bytes:
    return _encode(record, nmea_options(options))
