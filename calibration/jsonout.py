"""JSON output of the calibration commands: strict JSON, no NaN or Infinity.

Python's ``json`` writes ``NaN`` for a float nan, which JSON parsers reject.
A value that cannot be estimated (the std of one run) is ``null`` instead.
"""

from __future__ import annotations

import json
import math
from typing import Any


def finite_or_none(value: Any) -> Any:
    """``value`` with every NaN or infinite float, at any depth, replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    return value


def dumps(value: Any, indent: int | None = 2) -> str:
    """Strict JSON text (allow_nan=False makes a missed case an error, not bad output)."""
    return json.dumps(finite_or_none(value), indent=indent, allow_nan=False)
