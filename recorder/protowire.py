"""The protobuf wire format written and read by hand, for the project's own records.

upb builds and parses messages in C, but getting a record into and out of a upb
message (a constructor call with keyword arguments, ``ListFields``, a conversion
per field) costs several microseconds per message.  Writing and reading the few
wire types the records use directly is cheaper.

Only what :mod:`recorder.schemas` maps records to is handled: proto2 optional
and (unpacked) repeated ``sint64``, ``int32``, ``bool``, ``double``, ``string``,
``bytes`` and nested messages.  Anything else (a value of an unexpected type, a
packed or unknown field, a wire type the schema does not say, malformed bytes,
a repeated occurrence of a nested message, which protobuf would merge) raises
:class:`NotWire`, and the caller takes the upb path, which then gives the
reference result or error.
"""

from __future__ import annotations

import dataclasses
import struct
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

VARINT, FIXED64, LENGTH = 0, 1, 2  # the wire types used here

_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1
_UINT64 = 2**64


class NotWire(Exception):  # noqa: N818 (a signal to take the upb path, not an error)
    """A value or payload this module does not handle: use upb instead."""


def key(number: int, wire_type: int) -> int:
    """A field's tag, before varint encoding."""
    return number << 3 | wire_type


def varint(n: int) -> bytes:
    """``n`` (0 <= n < 2**64) as a base-128 varint: seven bits a byte, low ones first,
    the top bit set on every byte but the last."""
    if n < 0x80:
        return _ONE_BYTE[n]
    length = _VARINT_LENGTH[n.bit_length()]
    # Spreads the 7-bit groups to a byte each in three halvings (28-bit groups to
    # 32-bit lanes, 14 to 16, 7 to 8): a third of a loop's cost for a time in ns.
    x = n & 0xFFFFFFF | (n >> 28 & 0xFFFFFFF) << 32 | (n >> 56) << 64
    x = x & 0x3FFF_0000_3FFF_0000_3FFF | (x & 0x0FFF_C000_0FFF_C000_0FFF_C000) << 2
    x = x & 0x007F_007F_007F_007F_007F_007F | (x & 0x3F80_3F80_3F80_3F80_3F80_3F80) << 1
    return (x | _MORE_FOLLOWS[length]).to_bytes(length, "little")


_ONE_BYTE = [bytes([n]) for n in range(0x80)]
_VARINT_LENGTH = [max(1, (bits + 6) // 7) for bits in range(65)]  # by n.bit_length()
_MORE_FOLLOWS = [int.from_bytes(b"\x80" * (length - 1), "little") for length in range(11)]


# -- writing ----------------------------------------------------------------------------

# Appends one field (tag and value) to a message being written; raises NotWire.
FieldWriter = Callable[[bytearray, Any], None]


@dataclasses.dataclass(frozen=True, slots=True)
class MessageWriter:
    """The fields of one message type, in field number order (as upb writes them)."""

    get_values: Callable[[Any], tuple[Any, ...]]  # record -> its field values
    writers: tuple[FieldWriter, ...]  # one per value; a None value is an unset field

    def write(self, out: bytearray, obj: Any) -> None:
        for value, write in zip(self.get_values(obj), self.writers, strict=True):
            if value is not None:
                write(out, value)


def sint64_writer(number: int) -> FieldWriter:
    tag = varint(key(number, VARINT))

    def write(out: bytearray, value: Any) -> None:
        if type(value) is not int or not _INT64_MIN <= value <= _INT64_MAX:
            raise NotWire
        out += tag
        out += varint(value << 1 if value >= 0 else ~value << 1 | 1)  # zigzag

    return write


def int32_writer(number: int) -> FieldWriter:
    """An ``int``-like value (an IntEnum member); a negative one is ten bytes, as int64."""
    tag = varint(key(number, VARINT))

    def write(out: bytearray, value: Any) -> None:
        if not isinstance(value, int):
            raise NotWire
        n = int(value)
        if not _INT32_MIN <= n <= _INT32_MAX:
            raise NotWire
        out += tag
        out += varint(n % _UINT64)

    return write


def bool_writer(number: int) -> FieldWriter:
    tag = varint(key(number, VARINT))
    true, false = tag + b"\x01", tag + b"\x00"

    def write(out: bytearray, value: Any) -> None:
        if type(value) is not bool:
            raise NotWire
        out += true if value else false

    return write


def double_writer(number: int) -> FieldWriter:
    tag = varint(key(number, FIXED64))
    pack = struct.Struct(f"<{len(tag)}sd").pack  # tag and value in one call

    def write(out: bytearray, value: Any) -> None:
        if type(value) is not float:
            raise NotWire
        out += pack(tag, value)

    return write


def bytes_writer(number: int) -> FieldWriter:
    tag = varint(key(number, LENGTH))

    def write(out: bytearray, value: Any) -> None:
        if type(value) is not bytes:
            raise NotWire
        out += tag
        out += varint(len(value))
        out += value

    return write


def string_writer(number: int, enum_type: type[Any] | None = None) -> FieldWriter:
    """A ``str``; with ``enum_type`` (a StrEnum), a member, written as its value."""
    tag = varint(key(number, LENGTH))

    def write(out: bytearray, value: Any) -> None:
        if enum_type is not None:
            if type(value) is not enum_type:
                raise NotWire
            value = value.value
        if type(value) is not str:
            raise NotWire
        try:
            raw = value.encode()
        except UnicodeEncodeError:  # lone surrogates
            raise NotWire from None
        out += tag
        out += varint(len(raw))
        out += raw

    return write


def message_writer(number: int, record_type: type[Any], nested: MessageWriter) -> FieldWriter:
    """A nested record; one with every field unset is still written (empty)."""
    tag = varint(key(number, LENGTH))

    def write(out: bytearray, value: Any) -> None:
        if type(value) is not record_type:
            raise NotWire
        body = bytearray()
        nested.write(body, value)
        out += tag
        out += varint(len(body))
        out += body

    return write


def repeated_writer(write_one: FieldWriter) -> FieldWriter:
    """A tuple (or list) of values, each as its own field (proto2 unpacked)."""

    def write(out: bytearray, values: Any) -> None:
        if type(values) is not tuple and type(values) is not list:
            raise NotWire
        for value in values:
            write_one(out, value)

    return write


# -- reading ----------------------------------------------------------------------------

# What a field's payload is read as.
SINT64, INT32, BOOL, DOUBLE, STRING, BYTES, MESSAGE = range(7)
_WIRE_TYPE = {
    SINT64: VARINT,
    INT32: VARINT,
    BOOL: VARINT,
    DOUBLE: FIXED64,
    STRING: LENGTH,
    BYTES: LENGTH,
    MESSAGE: LENGTH,
}


class FieldReader(NamedTuple):  # a tuple: unpacked in one step per field read
    name: str
    kind: int  # SINT64, ..., MESSAGE
    repeated: bool
    nested: MessageReader | None  # the nested message's fields, for MESSAGE


@dataclasses.dataclass(frozen=True, slots=True)
class MessageReader:
    """The fields of one message type as a schema states them, by tag."""

    by_tag: dict[int, FieldReader]

    @classmethod
    def of(cls, numbered: Sequence[tuple[int, FieldReader]]) -> MessageReader:
        return cls({key(number, _WIRE_TYPE[f.kind]): f for number, f in numbered})


_unpack_double = struct.Struct("<d").unpack_from


def read_message(data: bytes, fields: MessageReader) -> dict[str, Any]:
    """The fields present in ``data``, by name: a repeated field as a list, a nested
    message as a dict of its own fields.  Raises NotWire."""
    try:
        return _read(data, fields.by_tag)
    except (IndexError, struct.error):  # a field runs past the end
        raise NotWire from None


def _read(data: bytes, by_tag: dict[int, FieldReader]) -> dict[str, Any]:
    values: dict[str, Any] = {}
    pos = 0
    end = len(data)
    while pos < end:
        tag = data[pos]
        pos += 1
        if tag > 0x7F:  # two bytes (field numbers 16..2047); longer or overlong: upb's
            second = data[pos]
            pos += 1
            if not 0 < second <= 0x7F:
                raise NotWire
            tag = tag & 0x7F | second << 7
        field = by_tag.get(tag)
        if field is None:
            raise NotWire
        name, kind, repeated, nested = field
        value: Any
        if kind == DOUBLE:
            value = _unpack_double(data, pos)[0]
            pos += 8
        else:
            n = data[pos]
            pos += 1
            if n > 0x7F:
                n, pos = _read_varint_rest(data, pos, n)
            if kind == SINT64:
                value = n >> 1 ^ -(n & 1)  # zigzag
            elif kind == INT32:
                n &= 0xFFFFFFFF  # as upb: the low 32 bits, two's complement
                value = n - 0x100000000 if n > _INT32_MAX else n
            elif kind == BOOL:
                value = n != 0
            else:  # length-delimited: n is the length
                start = pos
                pos += n
                if pos > end:
                    raise NotWire
                if kind == STRING:
                    try:
                        value = data[start:pos].decode()
                    except UnicodeDecodeError:  # upb hands such a string back as bytes
                        raise NotWire from None
                elif kind == BYTES:
                    value = data[start:pos]
                else:
                    assert nested is not None
                    value = _read(data[start:pos], nested.by_tag)
        if repeated:
            found = values.get(name)
            if found is None:
                values[name] = [value]
            else:
                found.append(value)
        elif kind == MESSAGE and name in values:
            raise NotWire  # a second occurrence merges into the first: leave it to upb
        else:
            values[name] = value  # the last occurrence wins
    return values


def _read_varint_rest(data: bytes, pos: int, first: int) -> tuple[int, int]:
    """A varint whose first byte ``first`` (with the top bit set) is already read."""
    n = first & 0x7F
    shift = 7
    b = data[pos]
    while b > 0x7F:
        n |= (b & 0x7F) << shift
        shift += 7
        pos += 1
        b = data[pos]
    if shift > 63:  # longer than ten bytes
        raise NotWire
    n |= b << shift
    if n >= _UINT64:  # upb drops the excess bits of a tenth byte; not handled here
        raise NotWire
    return n, pos + 1
