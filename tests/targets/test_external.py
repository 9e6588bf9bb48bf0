"""The real sets nobody in the project wrote, against the peers' own programs.

TopoDroid's calibration classes were run unchanged on each set (``topodroid/*.json``: ``bh`` is
linear, ``bhnl`` non-linear; float32), and TopoLinux's ``tlx_calib`` on the two 2012 sets
(double precision, four printed decimals). See each folder's SOURCE.md.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import distoxcal

from ..conftest import DATA

EXT = DATA / "external"
REFS = sorted(EXT.glob("*/topodroid/*.json"))
ALGORITHM = {"bh": "linear", "bhnl": "nonlinear"}
#: Where convergence is slow, float32 (TopoDroid) and float64 part by this many iterations.
SLOW = {("LWB-RR1-gyflip", "bhnl"): (50, 48), ("will2", "bh"): (172, 174)}


def words(hexstr: str) -> np.ndarray:
    return np.frombuffer(bytes.fromhex(hexstr)[:48], dtype="<i2").astype(int)


def test_every_peer_output_is_here() -> None:
    assert len(REFS) == 16
    assert {p.parent.parent.name for p in REFS} == {
        "ponycal-lwb-rr1", "sap5-calibration-tests", "topolinux-log-2012"}


def compute(ref: dict[str, Any]) -> dict[str, Any]:
    shots = distoxcal.load(EXT / ref["input"])
    r = distoxcal.calibrate(shots, algorithm=ALGORITHM[ref["algorithm"]], groups=ref["policy"],
                            eps=ref["eps"], max_iterations=ref["max_iterations"])
    return r.to_dict()


@pytest.mark.parametrize("path", REFS, ids=lambda p: p.name.removesuffix(".json"))
def test_against_topodroid(path: Path) -> None:
    ref = json.loads(path.read_text())
    got = compute(ref)
    name, algo = path.name.removesuffix(".json").rsplit(".", 1)
    assert got["converged"] == ref["converged"]
    if not ref["converged"]:
        # Both stop at the limit; after 200 iterations float32 and float64 drift apart, so the
        # coefficients are not compared (SOURCE.md: up to 0.29 on pufine).
        assert got["iterations"] == ref["iterations"] == ref["max_iterations"]
        return
    if (name, algo) in SLOW:
        assert (got["iterations"], ref["iterations"]) == SLOW[(name, algo)]
    else:
        assert abs(got["iterations"] - ref["iterations"]) <= 2
    for k in ("aG", "bG", "aM", "bM", "nL"):
        np.testing.assert_allclose(np.array(got[k]), np.array(ref[k]), atol=1e-4, rtol=0,
                                   err_msg=k)
    assert np.max(np.abs(words(got["coeff_hex"]) - words(ref["coeff_hex"]))) <= 1
    for k in ("delta_deg", "delta_stddev_deg", "max_error_deg", "delta_bh"):
        assert got[k] == pytest.approx(ref[k], abs=1e-3), k
    assert got["dip_deg"] == pytest.approx(ref["dip_deg"], abs=0.01)
    assert "roll_diff_deg" not in ref  # these outputs carry TopoDroid's roll figure only
    assert got["roll_diff_topodroid_deg"] == pytest.approx(ref["roll_diff_topodroid_deg"],
                                                           abs=0.01)
    np.testing.assert_allclose(got["shot_errors_deg"], ref["shot_errors_deg"], atol=1e-3, rtol=0)


def read_tlx(path: Path) -> dict[str, Any]:
    """tlx_calib's coefficient file: the 48-byte block in hex, then its printed coefficients."""
    lines = path.read_text().splitlines()
    block = bytes(int(t, 16) for ln in lines[:6] for t in ln.split())
    k = lines.index("Calibration coeffs.")
    rows = [[float(x) for x in ln.split(":")[1].split()] for ln in lines[k + 1:k + 9]]
    return {"block": block, "bG": rows[0], "aG": rows[1:4], "bM": rows[4], "aM": rows[5:8]}


@pytest.mark.parametrize("name", ["tl2012-a", "tl2012-b"])
def test_against_tlx_calib(name: str) -> None:
    d = EXT / "topolinux-log-2012"
    tlx = read_tlx(d / "tlx_calib" / f"{name}.coeff")
    got = compute({"input": f"topolinux-log-2012/{name}.csv", "algorithm": "bh",
                   "policy": "file", "eps": 1e-6, "max_iterations": 200})
    assert got["converged"]
    # tlx_calib prints four decimals: within half a unit of the last one.
    for k in ("aG", "bG", "aM", "bM"):
        np.testing.assert_allclose(np.array(got[k]), np.array(tlx[k]), atol=5e-5, rtol=0,
                                   err_msg=k)
    assert np.max(np.abs(words(got["coeff_hex"]) - words(tlx["block"].hex()))) <= 1
    # It prints "M dip angle" as 90 deg minus the dip, to two decimals.
    printed = float((d / "tlx_calib" / f"{name}.stderr").read_text().split()[-1])
    assert got["dip_deg"] == pytest.approx(90.0 - printed, abs=0.005)


@pytest.mark.parametrize("name", ["tl2012-a", "tl2012-b"])
def test_topolinux_input_reads_alike(name: str) -> None:
    d = EXT / "topolinux-log-2012"
    a = distoxcal.calibrate(d / f"{name}.csv", algorithm="linear")
    b = distoxcal.calibrate(d / f"{name}.topolinux.txt", algorithm="linear")
    assert a.coefficients.block == b.coefficients.block and a.iterations == b.iterations
