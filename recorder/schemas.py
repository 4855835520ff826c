"""Protobuf schemas of the recorded messages, and the codec between them and records.

The project's own messages (package ``memsnav``) are derived field by field
from the record dataclasses of :mod:`drivers.records` and :mod:`fusion.pose`,
so a record and its recorded form cannot drift apart.  The mapping:

=====================  =====================================================
dataclass field        protobuf (proto2, every field ``optional``)
=====================  =====================================================
``int``                ``sint64`` (ns times, counters; negative values stay small)
``float``              ``double``
``str`` / ``bytes``    ``string`` / ``bytes``
``bool``               ``bool``
``IntEnum``            ``int32`` (the enum's value)
``StrEnum``            ``string`` (the enum's value)
nested dataclass       nested message (``Stamp``, ``SatelliteInfo``)
``tuple[X, ...]``      ``repeated X``
``X | None``           ``optional X``; ``None`` is an unset field
=====================  =====================================================

Field numbers follow the dataclass field order.  Reading never relies on
them: :class:`MessageCodec` parses a payload with the schema stored in the
file and maps fields back by name, so files stay readable after fields are
appended to a record.

Foxglove's well-known schemas (``foxglove.LocationFix``, ``foxglove.Log``,
...) come from ``foxglove-schemas-protobuf``; their MCAP schema data is the
binary ``FileDescriptorSet`` of the type and its dependencies, which is what
the Foxglove app and ``@mcap/core`` decode.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import types
import typing
from collections.abc import Callable
from functools import cache
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message

from drivers.records import (
    ClockState,
    ClockStatus,
    CompassReading,
    DeviceReply,
    GpsFix,
    GpsTimeMark,
    ImuSample,
    MagneticField,
    PpsEdge,
    RawChunk,
    SatelliteInfo,
    SatelliteView,
    Stamp,
    TruthState,
)
from fusion.pose import Pose

PACKAGE = "memsnav"

# Every dataclass that is recorded with its own schema (nested ones included).
RECORDED_TYPES: tuple[type[Any], ...] = (
    Stamp,
    SatelliteInfo,
    ImuSample,
    GpsFix,
    SatelliteView,
    GpsTimeMark,
    ClockStatus,
    CompassReading,
    MagneticField,
    DeviceReply,
    PpsEdge,
    ClockState,
    TruthState,
    RawChunk,
    Pose,
)
TYPE_BY_SCHEMA: dict[str, type[Any]] = {f"{PACKAGE}.{t.__name__}": t for t in RECORDED_TYPES}

_FDP = descriptor_pb2.FieldDescriptorProto


@dataclasses.dataclass(frozen=True, slots=True)
class _FieldSpec:
    name: str
    kind: str  # "scalar", "int_enum", "str_enum", "message"
    proto_type: int
    repeated: bool
    optional: bool
    py_type: Any  # enum class, nested dataclass, or the scalar type


def _field_specs(cls: type[Any]) -> tuple[_FieldSpec, ...]:
    hints = typing.get_type_hints(cls)
    specs = []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        optional = False
        repeated = False
        if typing.get_origin(hint) in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(hint) if a is not type(None)]
            if len(args) != 1:
                raise TypeError(f"{cls.__name__}.{f.name}: unsupported union {hint}")
            hint, optional = args[0], True
        if typing.get_origin(hint) is tuple:
            hint, repeated = typing.get_args(hint)[0], True
        specs.append(_spec(cls, f.name, hint, optional, repeated))
    return tuple(specs)


def _spec(cls: type[Any], name: str, hint: Any, optional: bool, repeated: bool) -> _FieldSpec:
    if isinstance(hint, type) and issubclass(hint, enum.IntEnum):
        return _FieldSpec(name, "int_enum", _FDP.TYPE_INT32, repeated, optional, hint)
    if isinstance(hint, type) and issubclass(hint, enum.StrEnum):
        return _FieldSpec(name, "str_enum", _FDP.TYPE_STRING, repeated, optional, hint)
    if dataclasses.is_dataclass(hint):
        return _FieldSpec(name, "message", _FDP.TYPE_MESSAGE, repeated, optional, hint)
    scalar = {
        bool: _FDP.TYPE_BOOL,
        int: _FDP.TYPE_SINT64,
        float: _FDP.TYPE_DOUBLE,
        str: _FDP.TYPE_STRING,
        bytes: _FDP.TYPE_BYTES,
    }
    if hint in scalar:
        return _FieldSpec(name, "scalar", scalar[hint], repeated, optional, hint)
    raise TypeError(f"{cls.__name__}.{name}: no protobuf mapping for {hint}")


def _file_proto() -> descriptor_pb2.FileDescriptorProto:
    fp = descriptor_pb2.FileDescriptorProto(
        name=f"{PACKAGE}/records.proto", package=PACKAGE, syntax="proto2"
    )
    for cls in RECORDED_TYPES:
        msg = fp.message_type.add(name=cls.__name__)
        for number, spec in enumerate(_field_specs(cls), start=1):
            field = msg.field.add(
                name=spec.name,
                number=number,
                type=spec.proto_type,  # type: ignore[arg-type,unused-ignore]
                label=_FDP.LABEL_REPEATED if spec.repeated else _FDP.LABEL_OPTIONAL,
            )
            if spec.kind == "message":
                field.type_name = f".{PACKAGE}.{spec.py_type.__name__}"
    return fp


@cache
def _own_pool() -> descriptor_pool.DescriptorPool:
    pool = descriptor_pool.DescriptorPool()
    pool.Add(_file_proto())
    return pool


def descriptor_set(file: Any) -> bytes:
    """The binary FileDescriptorSet of ``file`` and everything it imports (deps first)."""
    fds = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(f: Any) -> None:
        if f.name in seen:
            return
        seen.add(f.name)
        for dep in f.dependencies:
            add(dep)
        f.CopyToProto(fds.file.add())

    add(file)
    return fds.SerializeToString()


@dataclasses.dataclass(frozen=True, slots=True)
class Schema:
    """What an MCAP Schema record holds."""

    name: str
    encoding: str
    data: bytes


def own_schema(cls: type[Any]) -> Schema:
    found = _own_schemas.get(cls)
    if found is not None:
        return found
    desc = _own_pool().FindMessageTypeByName(f"{PACKAGE}.{cls.__name__}")
    found = _own_schemas[cls] = Schema(desc.full_name, "protobuf", descriptor_set(desc.file))
    return found


_own_schemas: dict[type[Any], Schema] = {}


def foxglove_schema(message_class: type[Message]) -> Schema:
    found = _foxglove_schemas.get(message_class)
    if found is None:
        desc = message_class.DESCRIPTOR
        found = Schema(desc.full_name, "protobuf", descriptor_set(desc.file))
        _foxglove_schemas[message_class] = found
    return found


_foxglove_schemas: dict[type[Message], Schema] = {}


def _own_class(cls: type[Any]) -> type[Message]:
    found = _own_classes.get(cls)
    if found is None:
        desc = _own_pool().FindMessageTypeByName(f"{PACKAGE}.{cls.__name__}")
        found = _own_classes[cls] = message_factory.GetMessageClass(desc)
    return found


_own_classes: dict[type[Any], type[Message]] = {}


# -- encoding ---------------------------------------------------------------------------


def encode_record(obj: Any) -> bytes:
    """A record dataclass as its ``memsnav.<Type>`` protobuf payload."""
    message_class, plan = _encode_plan(type(obj))
    return message_class(**_message_fields(obj, plan)).SerializeToString()


# (field name, None for a value protobuf takes as it is, else the conversion)
_EncodePlan = tuple[tuple[str, Callable[[Any], Any] | None], ...]


def _message_fields(obj: Any, plan: _EncodePlan) -> dict[str, Any]:
    """The fields of ``obj`` that are set, as keyword arguments of its message class
    (one constructor call builds the message: much cheaper than a setattr per field)."""
    fields = {}
    for name, convert in plan:
        value = getattr(obj, name)
        if value is not None:
            fields[name] = value if convert is None else convert(value)
    return fields


def _encode_plan(cls: type[Any]) -> tuple[type[Message], _EncodePlan]:
    found = _encode_plans.get(cls)
    if found is None:
        plan = tuple((spec.name, _converter(spec)) for spec in _field_specs_cached(cls))
        found = _encode_plans[cls] = (_own_class(cls), plan)
    return found


_encode_plans: dict[type[Any], tuple[type[Message], _EncodePlan]] = {}


def _converter(spec: _FieldSpec) -> Callable[[Any], Any] | None:
    one: Callable[[Any], Any] | None
    if spec.kind == "message":
        nested = tuple((s.name, _converter(s)) for s in _field_specs_cached(spec.py_type))
        # a nested record as a dict of its fields; an all-default one is still present
        one = functools.partial(_message_fields, plan=nested)
    elif spec.kind == "int_enum":
        one = int
    elif spec.kind == "str_enum":
        one = _enum_value
    else:
        one = None
    if not spec.repeated:
        return one
    if one is None:
        return list
    convert = one
    return lambda values: [convert(v) for v in values]


def _enum_value(value: Any) -> str:
    return str(value.value)


def _field_specs_cached(cls: type[Any]) -> tuple[_FieldSpec, ...]:
    found = _specs.get(cls)
    if found is None:
        found = _specs[cls] = _field_specs(cls)
    return found


_specs: dict[type[Any], tuple[_FieldSpec, ...]] = {}


# -- decoding ---------------------------------------------------------------------------


class MessageCodec:
    """Decodes payloads of one schema, as stored in a file, back to Python objects.

    Own schemas decode to their dataclass; other protobuf schemas (Foxglove's)
    decode to the protobuf message object.
    """

    def __init__(self, schema_name: str, schema_data: bytes) -> None:
        fds = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
        pool = descriptor_pool.DescriptorPool()
        for fp in fds.file:
            pool.Add(fp)
        desc = pool.FindMessageTypeByName(schema_name)
        self.schema_name = schema_name
        self._message_class = message_factory.GetMessageClass(desc)
        record_type = TYPE_BY_SCHEMA.get(schema_name)
        self._reader = None if record_type is None else _record_reader(record_type, desc)

    def decode(self, data: bytes) -> Any:
        msg = self._message_class.FromString(data)
        if self._reader is None:
            return msg
        return self._reader.to_record(msg)


@dataclasses.dataclass(frozen=True, slots=True)
class _DecodePlan:
    # field name -> None (protobuf's value is the record's) or the conversion to apply
    convert: dict[str, Callable[[Any], Any] | None]
    unset: dict[str, Any]  # what an absent field means: None if optional, () if repeated
    construct: Callable[..., Any]  # the record class


def _decode_plan(cls: type[Any]) -> _DecodePlan:
    found = _plans.get(cls)
    if found is None:
        specs = _field_specs_cached(cls)
        unset: dict[str, Any] = {s.name: () for s in specs if s.repeated}
        unset |= {s.name: None for s in specs if s.optional and not s.repeated}
        found = _plans[cls] = _DecodePlan(
            {s.name: _from_wire(s, _value_from_wire(s)) for s in specs},
            unset,
            cls,
        )
    return found


_plans: dict[type[Any], _DecodePlan] = {}


def _value_from_wire(spec: _FieldSpec) -> Callable[[Any], Any] | None:
    """How one protobuf value of the field becomes the record's (None: as it is); a
    nested message's fields are mapped by name (:func:`_by_name_reader`)."""
    if spec.kind == "message":
        return _by_name_reader(spec.py_type).to_record
    if spec.kind in ("int_enum", "str_enum"):
        return _enum_member(spec.py_type)
    return None


def _from_wire(spec: _FieldSpec, one: Callable[[Any], Any] | None) -> Callable[[Any], Any] | None:
    """How protobuf's value of the field becomes the record's (None: as it is), given
    how one value does (``one``, None: as it is): a repeated field's values, each."""
    if not spec.repeated:
        return one
    if one is None:
        return tuple
    convert = one
    return lambda values: tuple([convert(v) for v in values])


def _enum_member(enum_type: Any) -> Callable[[Any], Any]:
    """value -> member by a dict lookup (calling the enum class costs ~10x more); a
    value the enum does not know still raises as the enum class does."""
    members = {m.value: m for m in enum_type}

    def member(value: Any) -> Any:
        found = members.get(value)
        return enum_type(value) if found is None else found

    return member


@dataclasses.dataclass(frozen=True, slots=True)
class _RecordReader:
    """Messages of one schema (a file's) as records of ``plan``'s class.  Fields the
    message carries (ListFields: one call) are mapped to the record's by name; unknown
    ones (a newer writer) are ignored, absent ones are None / () or the dataclass
    default.  ``by_field`` holds that mapping looked up once per field of the schema,
    so a decoded field costs one dict lookup; a field not in it goes by name."""

    # the schema's field -> (record field name, conversion or None), fields the record has
    by_field: dict[Any, tuple[str, Callable[[Any], Any] | None]]
    plan: _DecodePlan

    def to_record(self, msg: Any) -> Any:
        plan = self.plan
        values = dict(plan.unset)
        by_field = self.by_field
        for fd, value in msg.ListFields():
            field = by_field.get(fd)
            if field is not None:
                name, how = field
            else:  # a field the record does not have, or an extension: by name, as ever
                name = fd.name
                if name not in plan.convert:
                    continue
                how = plan.convert[name]
            values[name] = value if how is None else how(value)
        return plan.construct(**values)


def _by_name_reader(cls: type[Any]) -> _RecordReader:
    """The reader of a message whose schema is not known beforehand: every field by name."""
    found = _by_name_readers.get(cls)
    if found is None:
        found = _by_name_readers[cls] = _RecordReader({}, _decode_plan(cls))
    return found


_by_name_readers: dict[type[Any], _RecordReader] = {}


def _record_reader(cls: type[Any], desc: Any) -> _RecordReader:
    specs = {spec.name: spec for spec in _field_specs_cached(cls)}
    plan = _decode_plan(cls)
    by_field: dict[Any, tuple[str, Callable[[Any], Any] | None]] = {}
    for fd in desc.fields:
        spec = specs.get(fd.name)
        if spec is None:
            continue
        if spec.kind == "message" and fd.message_type is not None:
            how = _from_wire(spec, _record_reader(spec.py_type, fd.message_type).to_record)
        else:  # not a message in this schema: whatever the mapping by name makes of it
            how = plan.convert[fd.name]
        by_field[fd] = (fd.name, how)
    return _RecordReader(by_field, plan)


Decode = Callable[[bytes], Any]
