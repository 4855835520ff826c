"""ImuSample / DeviceReply -> the exact bytes an RGA300CA-class unit sends.

Values are quantised as the device does (nearest count, clipped to the
word's range); a field the record does not carry (``None``) goes out as 0,
since the wire has no "invalid" marker.  For any valid packet,
``encode(decode(packet)) == packet``.
"""

from __future__ import annotations

import struct

from drivers.records import DeviceReply, ImuSample, Record
from drivers.rga300ca import spec
from drivers.rga300ca.decoder import linear_scales
from drivers.rga300ca.options import Rga300caOptions

_RANGE = {"I16": (-32768, 32767), "U16": (0, 65535), "U32": (0, 2**32 - 1), "U8": (0, 255)}
_REPLY_BYTES = {kind: bytes([b]) for b, kind in spec.SINGLE_BYTE_REPLIES.items()}


class Rga300caEncoder:
    def __init__(self, options: Rga300caOptions) -> None:
        self._layout = spec.AA55 if options.variant == "aa55" else spec.DMU_SCALED
        scales = linear_scales(options)
        self._plan = tuple(
            (f.name, _RANGE[f.wire], None if f.kind == "raw" else scales[f.kind])
            for f in self._layout.fields
        )

    def encode(self, record: Record) -> bytes:
        if isinstance(record, ImuSample):
            return self.sample(record)
        if isinstance(record, DeviceReply):
            return reply_bytes(record)
        raise TypeError(f"rga300ca cannot encode {type(record).__name__}")

    def sample(self, sample: ImuSample) -> bytes:
        words = []
        for name, (lo, hi), scale in self._plan:
            value = getattr(sample, name)
            if value is None:
                raw = 0
            elif scale is None:
                raw = int(value)
            else:
                raw = round((value - scale[1]) / scale[0])
            words.append(min(hi, max(lo, raw)))
        return with_checksum(self._layout, self._layout.body.pack(*words))


def with_checksum(layout: spec.Layout, body: bytes) -> bytes:
    packet = layout.header + body
    total = sum(packet[layout.checksum_from :]) & layout.checksum_mask
    return packet + layout.checksum_struct.pack(total)


def reply_bytes(reply: DeviceReply) -> bytes:
    if reply.kind in _REPLY_BYTES:
        return _REPLY_BYTES[reply.kind]
    if reply.kind == "serial":
        if reply.value is None:
            raise ValueError("rga300ca serial reply needs value (the serial number)")
        return with_checksum(spec.SERIAL_REPLY, struct.pack(">I", reply.value))
    if reply.kind == "version":
        text = reply.text.encode("ascii")
        if b"$" in text or not text:
            raise ValueError("rga300ca version text must be non-empty and contain no '$'")
        return bytes([spec.VERSION_PREFIX]) + text + b"$"
    raise ValueError(f"rga300ca has no reply of kind {reply.kind!r}")
