"""JSON text as the cell writes it everywhere: standard (NaN and infinities become null), compact."""

from __future__ import annotations

import json
import math
from typing import Any


def finite(value: Any) -> Any:
    """``value`` with every non-finite float (nested in dicts, lists, tuples) replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    return value


def dumps(doc: Any) -> str:
    """``doc`` as compact, standard JSON text (NaN and infinities become null)."""
    return json.dumps(finite(doc), separators=(",", ":"), allow_nan=False, default=str)
