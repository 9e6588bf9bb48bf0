"""Where a download into a calibration stopped: kept in the database, beside its shots.

The state is written in the same transaction as the shots it brought, so that after a crash
the store holds either both or neither.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from distoxcal.errors import OptionError
from distoxcal.store._database import Database
from distoxcal.store._instruments import now

__all__ = ["get", "put"]


def put(db: Database, calibration_id: int, state: Mapping[str, Any]) -> None:
    """Remember ``state`` (a JSON-ready mapping) for the calibration; inside a transaction."""
    if not isinstance(state, Mapping):
        raise OptionError("state", type(state).__name__, "a dict")
    try:
        text = json.dumps(dict(state), allow_nan=False)
    except (TypeError, ValueError) as e:
        raise OptionError("state", str(e), "a JSON-ready dict") from None
    with db.atomic() as c:
        c.execute("INSERT INTO downloads (calibration_id, state, updated) VALUES (?, ?, ?) "
                  "ON CONFLICT (calibration_id) DO UPDATE SET state = excluded.state, "
                  "updated = excluded.updated", (calibration_id, text, now()))


def get(db: Database, calibration_id: int) -> dict[str, Any] | None:
    """The state last written for the calibration, or None (also when it is not a dict)."""
    r = db.conn.execute("SELECT state FROM downloads WHERE calibration_id = ?",
                        (calibration_id,)).fetchone()
    if r is None:
        return None
    try:
        d = json.loads(r[0])
    except (TypeError, ValueError, RecursionError):
        return None
    return d if isinstance(d, dict) else None
