"""Honeywell HMR3300 class compass: heading/magnetometer lines, replies, banner, commands.

Registry entry points (``drivers.registry``); ``options`` is the device's
table, see :class:`drivers.hmr3300.options.Hmr3300Options`.
"""

from __future__ import annotations

from collections.abc import Mapping

from drivers.hmr3300.decoder import Hmr3300Decoder
from drivers.hmr3300.encoder import Hmr3300Encoder
from drivers.hmr3300.framer import Hmr3300Framer
from drivers.hmr3300.options import Hmr3300Options, load_options
from drivers.records import Record


def make_framer(options: Mapping[str, object] | None = None) -> Hmr3300Framer:
    load_options(options)  # strict even though the framer needs no option
    return Hmr3300Framer()


def make_decoder(options: Mapping[str, object] | None = None) -> Hmr3300Decoder:
    return Hmr3300Decoder(load_options(options))


def encode(record: Record, options: Mapping[str, object] | None = None) -> bytes:
    return Hmr3300Encoder(load_options(options)).encode(record)


__all__ = [
    "Hmr3300Decoder",
    "Hmr3300Encoder",
    "Hmr3300Framer",
    "Hmr3300Options",
    "encode",
    "make_decoder",
    "make_framer",
]
