"""MessageCodec.decode against the reference decode (upb, then the mapping by name of
``_reference_to_record``): the same records, types, enum members and errors, for random
records, random and garbled bytes, and files whose schema differs from today's."""

from __future__ import annotations

import dataclasses
import enum
import struct
from collections.abc import Callable
from typing import Any

import pytest
from google.protobuf import descriptor_pb2
from hypothesis import given, settings
from hypothesis import strategies as st

from recorder import schemas

_SCALARS: dict[Any, st.SearchStrategy[Any]] = {
    int: st.integers(-(2**63), 2**63 - 1),
    float: st.floats(),  # NaN (of any payload), infinities and -0.0 included
    str: st.text(max_size=8),
    bytes: st.binary(max_size=8),
    bool: st.booleans(),
}


def records(cls: type[Any]) -> st.SearchStrategy[Any]:
    """Any value of a record type, every field optional or not set at random."""
    fields = {}
    for spec in schemas._field_specs(cls):
        if spec.kind == "message":
            one = st.deferred(lambda t=spec.py_type: records(t))
        elif spec.kind in ("int_enum", "str_enum"):
            one = st.sampled_from(list(spec.py_type))
        else:
            one = _SCALARS[spec.py_type]
        if spec.repeated:
            one = st.lists(one, max_size=3).map(tuple)
        if spec.optional:
            one = st.none() | one
        fields[spec.name] = one
    return st.builds(cls, **fields)


def _reference_decode(codec: schemas.MessageCodec, data: bytes) -> Any:
    record_type = schemas.TYPE_BY_SCHEMA[codec.schema_name]
    return _reference_to_record(record_type, codec._message_class.FromString(data))


def _reference_to_record(cls: type[Any], msg: Any) -> Any:
    """The plain mapping that schemas._RecordReader replaced: each field the message
    carries looked up by name in the decode plan."""
    plan = schemas._decode_plan(cls)
    values = dict(plan.unset)
    convert = plan.convert
    for fd, value in msg.ListFields():
        name = fd.name
        if name in convert:
            how = convert[name]
            values[name] = value if how is None else how(value)
    return plan.construct(**values)


def _outcome(decode: Callable[[bytes], Any], data: bytes) -> Any:
    """What decoding gives, exactly: each value with its type, floats by their bits."""
    try:
        return ("ok", _exact(decode(data)))
    except Exception as e:  # the error is part of the outcome
        return ("error", type(e), str(e))


def _exact(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = dataclasses.fields(value)
        return type(value), tuple(_exact(getattr(value, f.name)) for f in fields)
    if isinstance(value, float):
        return float, struct.pack("<d", value)
    if isinstance(value, tuple):
        return tuple, tuple(_exact(v) for v in value)
    if isinstance(value, enum.Enum):
        return type(value), value.name
    return type(value), value


def _own_codec(cls: type[Any]) -> schemas.MessageCodec:
    schema = schemas.own_schema(cls)
    return schemas.MessageCodec(schema.name, schema.data)


def _assert_same_decode(codec: schemas.MessageCodec, data: bytes) -> None:
    expected = _outcome(lambda d: _reference_decode(codec, d), data)
    assert _outcome(codec.decode, data) == expected


@pytest.mark.parametrize("cls", schemas.RECORDED_TYPES, ids=lambda t: t.__name__)
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_decode_of_a_random_record_is_the_reference_decode(cls: type[Any], data: Any) -> None:
    record = data.draw(records(cls))
    payload = schemas.encode_record(record)
    codec = _own_codec(cls)
    _assert_same_decode(codec, payload)
    assert _exact(codec.decode(payload)) == _exact(record)


@pytest.mark.parametrize("cls", schemas.RECORDED_TYPES, ids=lambda t: t.__name__)
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_decode_of_random_or_garbled_bytes_is_the_reference_decode(
    cls: type[Any], data: Any
) -> None:
    payload = data.draw(
        st.binary(max_size=40) | records(cls).map(schemas.encode_record).flatmap(_garbled)
    )
    _assert_same_decode(_own_codec(cls), payload)


def _garbled(payload: bytes) -> st.SearchStrategy[bytes]:
    """A valid payload with one byte changed, a byte inserted, or cut short."""
    if not payload:
        return st.just(payload)
    index = st.integers(0, len(payload) - 1)
    byte = st.integers(0, 255)
    return st.one_of(
        st.tuples(index, byte).map(
            lambda ib: payload[: ib[0]] + bytes([ib[1]]) + payload[ib[0] + 1 :]
        ),
        st.tuples(index, byte).map(lambda ib: payload[: ib[0]] + bytes([ib[1]]) + payload[ib[0] :]),
        index.map(lambda i: payload[:i]),
    )


# -- files whose schema is not today's ----------------------------------------------------


def _newer(fp: descriptor_pb2.FileDescriptorProto) -> None:
    """A newer writer: every message has appended fields the records do not know."""
    for msg in fp.message_type:
        top = max(f.number for f in msg.field)
        msg.field.add(name="appended_text", number=top + 1, type=_FDP.TYPE_STRING)
        msg.field.add(name="appended_float", number=top + 2, type=_FDP.TYPE_FLOAT)


def _older(fp: descriptor_pb2.FileDescriptorProto) -> None:
    """An older writer: the last field of every message did not exist yet."""
    for msg in fp.message_type:
        del msg.field[-1]


def _renumbered(fp: descriptor_pb2.FileDescriptorProto) -> None:
    """Fields numbered back to front: the mapping is by name."""
    for msg in fp.message_type:
        count = len(msg.field)
        for i, field in enumerate(msg.field):
            field.number = count - i


def _retyped(fp: descriptor_pb2.FileDescriptorProto) -> None:
    """Every field a string: what does not fit the record fails as before."""
    for msg in fp.message_type:
        for field in msg.field:
            field.type = _FDP.TYPE_STRING
            field.ClearField("type_name")


_FDP = descriptor_pb2.FieldDescriptorProto
_VARIANTS = {"newer": _newer, "older": _older, "renumbered": _renumbered, "retyped": _retyped}


def _variant_codec(cls: type[Any], change: Callable[[Any], None]) -> schemas.MessageCodec:
    fp = schemas._file_proto()
    change(fp)
    fds = descriptor_pb2.FileDescriptorSet(file=[fp])
    return schemas.MessageCodec(f"{schemas.PACKAGE}.{cls.__name__}", fds.SerializeToString())


def _fill(message: Any, values: dict[str, Any]) -> None:
    """Sets what fits of ``values`` (a record's message fields, nested ones as dicts)
    in ``message``, and something in the appended fields."""
    known = {f.name: f for f in message.DESCRIPTOR.fields}
    for name, value in values.items():
        field = known.get(name)
        if field is None:
            continue
        if field.type == _FDP.TYPE_MESSAGE:
            container = getattr(message, name)
            if isinstance(value, list):
                for one in value:
                    _fill(container.add(), one)
            else:
                container.SetInParent()
                _fill(container, value)
            continue
        try:
            if isinstance(value, list):
                getattr(message, name).extend(value)
            else:
                setattr(message, name, value)
        except (TypeError, ValueError):  # not of this schema's type
            pass
    if "appended_text" in known:
        message.appended_text = "from a newer writer"
        message.appended_float = 0.5


@pytest.mark.parametrize("variant", _VARIANTS, ids=str)
@pytest.mark.parametrize("cls", schemas.RECORDED_TYPES, ids=lambda t: t.__name__)
@settings(max_examples=15, deadline=None)
@given(data=st.data())
def test_decode_by_another_schema_is_the_reference_decode(
    variant: str, cls: type[Any], data: Any
) -> None:
    codec = _variant_codec(cls, _VARIANTS[variant])
    record = data.draw(records(cls))
    _, plan = schemas._encode_plan(cls)
    message = codec._message_class()
    _fill(message, schemas._message_fields(record, plan))
    _assert_same_decode(codec, message.SerializeToString())
    _assert_same_decode(codec, schemas.encode_record(record))  # today's bytes, that schema
    _assert_same_decode(codec, data.draw(st.binary(max_size=30)))


def test_foxglove_schemas_still_decode_to_protobuf_messages() -> None:
    from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix

    schema = schemas.foxglove_schema(LocationFix)
    codec = schemas.MessageCodec(schema.name, schema.data)
    decoded = codec.decode(LocationFix(latitude=1.5).SerializeToString())
    assert decoded.latitude == 1.5
    assert decoded.DESCRIPTOR.full_name == "foxglove.LocationFix"
