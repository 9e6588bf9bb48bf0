"""`calib export` to every format reads back to the same fit, or says what the format cannot
carry (issue 21 item 9): the fit of the file read back is compared with the calibration's."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

import distoxcal
from distoxcal.io import FORMATS, writable

from ..conftest import DATA
from .conftest import A, js, run

TWO = str(DATA / "synthetic/two-sensors/calib.csv")


def imported(capsys: pytest.CaptureFixture[str], db: str, src: str, inst: str,
             name: str) -> None:
    """``src`` imported as calibration ``name`` of a new instrument ``inst``."""
    assert run(capsys, db, "instrument", "add", inst)[0] == 0
    js(capsys, db, "calib", "import", src, "--instrument", inst, "--name", name)


def fit(shots: distoxcal.Shots) -> np.ndarray:
    r = distoxcal.calibrate(shots, algorithm="linear", crossval=False)
    return np.asarray(r.figures.shot_errors_deg)


@pytest.mark.parametrize("fmt", writable())
@pytest.mark.parametrize("src", [A, TWO])
def test_every_export_reads_back_to_the_same_fit_or_says_what_is_lost(
        tmp_path: Path, db: str, capsys: pytest.CaptureFixture[str], fmt: str, src: str) -> None:
    imported(capsys, db, src, "cave", "jan")
    out = tmp_path / f"jan.{fmt}"
    code, _, err = run(capsys, db, "calib", "export", "jan", str(out), "--format", fmt)
    assert code == 0, err
    mine = distoxcal.load(src)
    back = distoxcal.load(out, format=fmt)
    assert len(back) == len(mine)
    same = np.allclose(fit(back), fit(mine), atol=0.01)  # degrees, per shot (first set)
    lost_groups = "cannot carry the groups" in err
    assert same != lost_groups, (fmt, err)
    lost_second = "the second set is lost" in err
    assert lost_second == (mine.raw2 is not None and "raw2" not in FORMATS[fmt].carries), err
    assert (back.raw2 is None) == (mine.raw2 is None or lost_second)
    if lost_groups:
        assert f"read back, its {len(mine)} shots come" in err


def test_sexytopo_s_groups_of_four_in_order_are_not_lost(
        tmp_path: Path, db: str, capsys: pytest.CaptureFixture[str]) -> None:
    """SexyTopo keeps no groups, and calibrate takes an ungrouped file in fours: distox2-a's
    groups are fours in order, so nothing is lost, and nothing is said."""
    imported(capsys, db, A, "cave", "jan")
    got = js(capsys, db, "calib", "export", "jan", str(tmp_path / "jan.json"))
    assert got["format"] == "sexytopo" and got["warnings"] == []


def test_a_sap5_cal_exported_again_keeps_firmware_conf_and_scale(
        tmp_path: Path, db: str, capsys: pytest.CaptureFixture[str]) -> None:
    """r3-sap5-export-loses-conf.sh: firmware and conf were dropped, and the field rescaled to
    a 50 uT mean (the file's is about 76 uT)."""
    src = tmp_path / "ai.cal"
    shutil.copy(DATA / "real/sap/cal_data/ai.json", src)
    imported(capsys, db, str(src), "sap", "ai")
    out = tmp_path / "out.cal"
    got = js(capsys, db, "calib", "export", "ai", str(out))
    assert got["warnings"] == []
    a, b = json.loads(src.read_text()), json.loads(out.read_text())
    assert list(b) == list(a) == ["name", "firmware", "shots", "conf"]
    assert b["firmware"] == a["firmware"] and b["conf"] == a["conf"]

    def mags(flat: list[float]) -> list[float]:
        return [math.dist(flat[i:i + 3], (0, 0, 0)) for i in range(0, len(flat), 3)
                if flat[i] == flat[i]]

    # within the count the store keeps (16000 counts for the file's mean field: 0.005 uT)
    mean = float(np.mean(mags(a["shots"]["mag"])))
    assert mags(b["shots"]["mag"]) == pytest.approx(mags(a["shots"]["mag"]), abs=mean / 16000)
