"""Protocol name -> the module that implements it, imported on demand.

Every protocol module (``drivers/<name>/__init__.py``) exposes three
functions; ``options`` is the device's configuration table (strict: a
protocol raises ``ValueError`` naming an unknown option)::

    make_framer(options: Mapping[str, object] | None = None) -> Framer
    make_decoder(options: Mapping[str, object] | None = None) -> Decoder
    encode(record: Record, options: Mapping[str, object] | None = None) -> bytes
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from types import ModuleType

from drivers.base import Decoder, Framer
from drivers.records import Record

PROTOCOLS: dict[str, str] = {
    "nmea": "drivers.nmea",
    "sirf": "drivers.sirf",
    "gps": "drivers.gps",  # NMEA and SiRF binary mixed on one stream
    "rga300ca": "drivers.rga300ca",
    "hmr3300": "drivers.hmr3300",
}


def protocol_module(name: str) -> ModuleType:
    try:
        return importlib.import_module(PROTOCOLS[name])
    except KeyError:
        raise ValueError(f"unknown protocol {name!r}; known: {', '.join(PROTOCOLS)}") from None


def make_framer(name: str, options: Mapping[str, object] | None = None) -> Framer:
    framer: Framer = protocol_module(name).make_framer(options)
    return framer


def make_decoder(name: str, options: Mapping[str, object] | None = None) -> Decoder:
    decoder: Decoder = protocol_module(name).make_decoder(options)
    return decoder


def encode(name: str, record: Record, options: Mapping[str, object] | None = None) -> bytes:
    data: bytes = protocol_module(name).encode(record, options)
    return data
