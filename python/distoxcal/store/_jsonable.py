"""What the store's objects have in common when they become JSON: a format version and no NaN.

Every ``to_dict()`` of the store (instruments, calibrations, shot tables, results, backups)
carries :data:`FORMAT_VERSION` and full-precision floats; a value that is not finite (NaN,
Infinity, as TopoDroid sometimes stores) becomes None, so that a listing never fails to print.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["FORMAT_VERSION", "finite"]

FORMAT_VERSION = 1
"""The version of the store's dict shapes; raised when a key changes meaning."""


def finite(x: Any) -> Any:
    """``x`` with every non-finite float (also inside lists and dicts) as None, arrays as lists.

    Examples
    --------
    >>> finite({"a": [1.5, float("nan")], "b": float("inf"), "c": "x"})
    {'a': [1.5, None], 'b': None, 'c': 'x'}

    """
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return x
    if isinstance(x, (float, np.floating)):
        f = float(x)
        return f if math.isfinite(f) else None
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, np.ndarray):
        return finite(x.tolist())
    if isinstance(x, Mapping):
        return {str(k): finite(v) for k, v in x.items()}
    if isinstance(x, Sequence) and not isinstance(x, (bytes, bytearray)):
        return [finite(v) for v in x]
    return x
