"""A faster constructor for the frozen slots dataclasses of :mod:`drivers.records`.

A frozen dataclass's ``__init__`` stores every field through one
``object.__setattr__`` call (to get past its own frozen ``__setattr__``); for
``GpsFix``'s 20 fields that costs more than decoding the sentences of the
fix.  :func:`fast_constructor` returns a twin: a plain (not frozen) slots
dataclass with the same fields, defaults and slot layout, whose ``__init__``
stores each field directly and whose ``__post_init__`` turns the new object
into the record class by ``__class__`` assignment (allowed because the
layouts are the same).  What a call returns is a genuine record: same type,
equality, hash, repr and pickling, and frozen from then on.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")


def fast_constructor(cls: type[T]) -> Callable[..., T]:
    """``cls(...)``'s drop-in replacement, same arguments; ``cls`` itself if it cannot be one."""
    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen or "__slots__" not in vars(cls):
        return cls
    specs: list[tuple[str, Any, Any]] = []
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if f.default is not dataclasses.MISSING:
            spec = dataclasses.field(default=f.default)
        elif f.default_factory is not dataclasses.MISSING:
            spec = dataclasses.field(default_factory=f.default_factory)
        else:
            spec = dataclasses.field()
        specs.append((f.name, f.type, spec))

    def become_record(self: object) -> None:
        self.__class__ = cls

    twin: type[T] = dataclasses.make_dataclass(
        f"{cls.__name__}Builder",
        specs,
        slots=True,
        namespace={"__post_init__": become_record},
    )
    same_layout = (
        vars(twin)["__slots__"] == vars(cls)["__slots__"]
        and twin.__basicsize__ == cls.__basicsize__
        and not hasattr(cls, "__post_init__")
    )
    return twin if same_layout else cls
