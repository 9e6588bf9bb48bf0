"""Hostile files uploaded to the workbench's import: one clean refusal each, never a 500 (issue 21
item 4; the upload's size limit is tests/web/test_limits.py's)."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from .conftest import DATA


@pytest.mark.parametrize(("name", "says"), [
    ("npz-bomb-240mb.npz", "declares 240000128 bytes inflated"),
    ("npz-claims-huge.npz", "claims shape (1000000000000,)"),
    ("npz-raw-pickle.npz", "is not a NumPy array"),
])
def test_a_hostile_npz_is_a_422(client: httpx.Client, name: str, says: str) -> None:
    """r3-npz-hostile.py: the 10^12 header and the pickles answered 500."""
    path: Path = DATA / "repro" / name
    r = client.post("/api/import", files={"file": (name, path.read_bytes())},
                    data={"instrument": "sap"})
    assert r.status_code == 422, r.text
    d = r.json()["detail"][0]
    assert d["loc"] == ["body", "file"] and says in d["msg"]


def test_the_same_file_appended_twice_is_refused_unless_forced(client: httpx.Client) -> None:
    """r3-append-twice.sh, on the web: the second append doubled every shot."""
    from .conftest import ONE_SET, imported

    cal = imported(client)
    with open(ONE_SET, "rb") as f:
        r = client.post("/api/import", files={"file": (ONE_SET.name, f)},
                        data={"instrument_id": "1", "append": "true", "name": cal["name"]})
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == ["body", "append"]
    again = imported(client, instrument_id="1", append="true", force="true", name=cal["name"])
    assert again["shots"] == 2 * cal["shots"] == 112
