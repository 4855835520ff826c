"""A faster constructor for the frozen slots dataclasses of :mod:`drivers.records`.

A frozen dataclass's ``__init__`` stores every field through one
``object.__setattr__`` call (to get past its own frozen ``__setattr__``); for
``GpsFix``'s 20 fields that costs more than decoding the sentences of the
fix.  :func:`fast_constructor` returns a function with the class's
``__init__`` signature that allocates a twin (a plain class with the same
slots), stores each field directly and turns the new object into the record
class by ``__class__`` assignment (allowed because the layouts are the
same).  The function is generated, as dataclasses generates ``__init__``, so
that a record costs one call: calling a class (``__new__``, ``__init__`` and
a ``__post_init__`` hook) costs more than the stores.  Generated code is worth
it because records are built per IMU sample: a Stamp costs 0.29 us this way,
0.66 us through a class call.  What a call returns is a genuine record: same
type, equality, hash, repr and pickling, and frozen from then on.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, ParamSpec, TypeVar

P = ParamSpec("P")
T = TypeVar("T")

_FACTORY = object()  # the default of an argument whose field has a default_factory


def fast_constructor(cls: Callable[P, T]) -> Callable[P, T]:
    """``cls(...)``'s drop-in replacement, same arguments; ``cls`` itself if it cannot be one."""
    params = getattr(cls, "__dataclass_params__", None)
    frozen_with_slots = params is not None and params.frozen and "__slots__" in vars(cls)
    if not isinstance(cls, type) or not frozen_with_slots:
        return cls
    fields = dataclasses.fields(cls)
    plain_fields = all(
        f.init and not f.kw_only and not f.name.startswith("_") and f.name != "record"
        for f in fields
    )
    if not plain_fields or hasattr(cls, "__post_init__") or cls.__bases__ != (object,):
        return cls
    slots = vars(cls)["__slots__"]
    twin = type(f"{cls.__name__}Builder", (), {"__slots__": slots})
    if twin.__basicsize__ != cls.__basicsize__ or tuple(slots) != tuple(f.name for f in fields):
        return cls
    return _generated_constructor(cls, twin, fields)


def _generated_constructor(
    cls: Callable[P, T], twin: type, fields: tuple[dataclasses.Field[Any], ...]
) -> Callable[P, T]:
    """``def build(a, b=default, ...)``: a twin, its fields stored, turned into ``cls``."""
    names: dict[str, Any] = {"_new": object.__new__, "_twin": twin, "_cls": cls}
    names["_FACTORY"] = _FACTORY
    arguments, stores = [], []
    for f in fields:
        value = f.name
        if f.default is not dataclasses.MISSING:
            names[f"_default_{f.name}"] = f.default
            arguments.append(f"{f.name}=_default_{f.name}")
        elif f.default_factory is not dataclasses.MISSING:
            names[f"_factory_{f.name}"] = f.default_factory
            arguments.append(f"{f.name}=_FACTORY")
            value = f"_factory_{f.name}() if {f.name} is _FACTORY else {f.name}"
        else:
            arguments.append(f.name)
        stores.append(f"    record.{f.name} = {value}\n")
    source = (
        f"def build({', '.join(arguments)}):\n"
        "    record = _new(_twin)\n"
        f"{''.join(stores)}"
        "    record.__class__ = _cls\n"
        "    return record\n"
    )
    exec(source, names)  # the source is made of the dataclass's own field names
    build: Callable[P, T] = names["build"]
    build.__qualname__ = build.__name__ = f"new_{cls.__name__}"
    build.__doc__ = f"A new {cls.__name__}: the arguments of {cls.__name__}(...)."
    return build
