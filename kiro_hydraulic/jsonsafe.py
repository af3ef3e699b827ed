"""JSON that strict parsers accept: no NaN or Infinity in anything kiro writes.

A non-finite number becomes ``null`` and its dotted path goes into ``null_reasons`` of the
top-level object with the reason (``"not finite (nan)"``), so a reader can tell "no value" from
"a value that was not a number".
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def finite(obj: Any) -> Any:
    """``obj`` with non-finite floats replaced by None; a top-level dict gains ``null_reasons``."""
    reasons: dict[str, str] = {}
    out = _walk(obj, "", reasons)
    if reasons and isinstance(out, dict):
        out["null_reasons"] = {**out.get("null_reasons", {}), **reasons}
    return out


def _walk(obj: Any, path: str, reasons: dict[str, str]) -> Any:
    if isinstance(obj, dict):
        return {k: _walk(v, f"{path}.{k}" if path else str(k), reasons) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_walk(v, f"{path}[{i}]", reasons) for i, v in enumerate(obj)]
    if isinstance(obj, np.ndarray):
        return _walk(obj.tolist(), path, reasons)
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        reasons[path or "value"] = f"not finite ({obj})"
        return None
    return obj


def dumps(obj: Any, **kwargs) -> str:
    """:func:`json.dumps` of :func:`finite` ``(obj)``; never writes NaN/Infinity (``allow_nan=False``)."""
    return json.dumps(finite(obj), allow_nan=False, **kwargs)
