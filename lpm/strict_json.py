"""Strict JSON for every document the project writes: no ``NaN`` or ``Infinity`` tokens.

Python's ``json`` writes ``NaN`` for a float NaN, which is not JSON (RFC 8259): strict parsers (JavaScript's
``JSON.parse``, jq, most other languages) refuse the whole file. :func:`dumps` writes a non-finite number as
``null`` and, for a document that is a JSON object, says where and what it was under the key
``"non_finite"`` (``{"fits.full.residuals.force_rms_N": "nan"}``): a missing value keeps its reason. NumPy
scalars and arrays become numbers and lists.
"""

from __future__ import annotations

import json
import math

__all__ = ["dumps", "NON_FINITE_KEY", "to_json_value"]

#: Where :func:`dumps` lists the non-finite numbers it wrote as null (path -> "nan", "inf" or "-inf").
NON_FINITE_KEY = "non_finite"


def to_json_value(obj, path: str = "", found: dict | None = None):
    """Return ``obj`` with non-finite floats as None (their paths and values in ``found``) and NumPy as Python."""
    if isinstance(obj, dict):
        return {str(k): to_json_value(v, f"{path}.{k}" if path else str(k), found) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_json_value(v, f"{path}[{i}]", found) for i, v in enumerate(obj)]
    if hasattr(obj, "tolist") and not isinstance(obj, (str, bytes)):  # NumPy arrays and scalars
        return to_json_value(obj.tolist(), path, found)
    if isinstance(obj, float) and not math.isfinite(obj):
        if found is not None:
            found[path] = "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
        return None
    return obj


def dumps(obj, **kwargs) -> str:
    """Return ``obj`` as strict JSON (``allow_nan=False``); non-finite numbers are null with their reason."""
    found: dict = {}
    value = to_json_value(obj, "", found)
    if found and isinstance(value, dict):
        value = {**value, NON_FINITE_KEY: {**value.get(NON_FINITE_KEY, {}), **found}}
    return json.dumps(value, allow_nan=False, **kwargs)
