"""Crossbow RGA300CA class IMU: 0xAA55 and DMU 0xFF packets, replies, commands.

Registry entry points (``drivers.registry``); ``options`` is the device's
table, see :class:`drivers.rga300ca.options.Rga300caOptions`.
"""

from __future__ import annotations

from collections.abc import Mapping

from drivers.records import Record
from drivers.rga300ca.decoder import Rga300caDecoder
from drivers.rga300ca.encoder import Rga300caEncoder
from drivers.rga300ca.framer import Rga300caFramer
from drivers.rga300ca.options import Rga300caOptions, load_options


def make_framer(options: Mapping[str, object] | None = None) -> Rga300caFramer:
    return Rga300caFramer(load_options(options))


def make_decoder(options: Mapping[str, object] | None = None) -> Rga300caDecoder:
    return Rga300caDecoder(load_options(options))


def encode(record: Record, options: Mapping[str, object] | None = None) -> bytes:
    return Rga300caEncoder(load_options(options)).encode(record)


__all__ = [
    "Rga300caDecoder",
    "Rga300caEncoder",
    "Rga300caFramer",
    "Rga300caOptions",
    "encode",
    "make_decoder",
    "make_framer",
]
