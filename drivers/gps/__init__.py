"""GPS receiver speaking NMEA and SiRF binary on one stream: framer, decoder, encoder.

Options are the NMEA and SiRF options in one flat table, plus ``encode_as``
(which wire format the encoder writes).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Literal

from drivers.base import Frame
from drivers.gps.framer import GpsFramer
from drivers.nmea import encoder as nmea_encoder
from drivers.nmea.decoder import NmeaDecoder
from drivers.nmea.options import NmeaOptions
from drivers.records import Record
from drivers.sirf import encoder as sirf_encoder
from drivers.sirf.decoder import SirfDecoder
from drivers.sirf.options import SirfOptions
from drivers.tables import ConfigError, from_table

__all__ = ["GpsDecoder", "GpsFramer", "encode", "make_decoder", "make_framer"]


@dataclass(frozen=True, slots=True)
class GpsOptions:
    nmea: NmeaOptions
    sirf: SirfOptions
    encode_as: Literal["nmea", "sirf"] = "nmea"


def gps_options(table: Mapping[str, object] | None, where: str = "gps") -> GpsOptions:
    """Split one flat table into the NMEA and SiRF options (each validated strictly)."""
    table = dict(table or {})
    encode_as = table.pop("encode_as", "nmea")
    if encode_as not in ("nmea", "sirf"):
        raise ConfigError(f"{where}.encode_as: {encode_as!r} is not one of 'nmea', 'sirf'")
    nmea_keys = {f.name for f in fields(NmeaOptions)}
    shared = {"reference_date"}  # the date the data is near: the same for both formats
    nmea = from_table(NmeaOptions, {k: v for k, v in table.items() if k in nmea_keys}, where)
    sirf_table = {k: v for k, v in table.items() if k not in nmea_keys or k in shared}
    sirf = from_table(SirfOptions, sirf_table, where)
    return GpsOptions(nmea, sirf, encode_as)


class GpsDecoder:
    """Hands each frame to the NMEA or SiRF decoder by the frame's protocol."""

    def __init__(self, options: GpsOptions) -> None:
        self.nmea = NmeaDecoder(options.nmea.reference_date)
        self.sirf = SirfDecoder(options.sirf)

    @property
    def stats(self) -> Counter[str]:
        return self.nmea.stats + self.sirf.stats

    def decode(self, frame: Frame) -> list[Record]:
        if frame.protocol == "sirf":
            return self.sirf.decode(frame)
        return self.nmea.decode(frame)

    def flush(self) -> list[Record]:
        return self.nmea.flush()


def make_framer(options: Mapping[str, object] | None = None) -> GpsFramer:
    o = gps_options(options)
    return GpsFramer(o.nmea.max_sentence_bytes, o.sirf.max_payload)


def make_decoder(options: Mapping[str, object] | None = None) -> GpsDecoder:
    return GpsDecoder(gps_options(options))


def encode(record: Record, options: Mapping[str, object] | None = None) -> bytes:
    o = gps_options(options)
    if o.encode_as == "sirf":
        return sirf_encoder.encode(record, o.sirf)
    return nmea_encoder.encode(record, o.nmea)
