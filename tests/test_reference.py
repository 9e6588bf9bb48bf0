"""Heeb's algorithm through the Python API and the command line against TopoDroid's results."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import distoxcal
from distoxcal.cli.main import main

from .conftest import DATA, read_json, reference_files

REFS = reference_files("linear", "nonlinear")


def test_all_reference_sets_are_here() -> None:
    assert len(REFS) == 30
    names = {p.name.split(".")[0] for p in REFS}
    assert {"distox1-c", "distox2-a", "distox2-b", "synthetic-clean"} <= names


def words(hexstr: str) -> np.ndarray:
    b = bytes.fromhex(hexstr)
    return np.frombuffer(b[:48], dtype="<i2").astype(int)


def compare(got: dict[str, Any], ref: dict[str, Any]) -> None:
    assert abs(got["iterations"] - ref["iterations"]) <= 1
    assert got["converged"] == ref["converged"]
    for k in ("aG", "bG", "aM", "bM", "nL"):
        np.testing.assert_allclose(np.array(got[k]), np.array(ref[k]), atol=1e-4, rtol=0, err_msg=k)
    for k in ("delta_deg", "delta_stddev_deg", "max_error_deg"):
        assert got[k] == pytest.approx(ref[k], abs=1e-3), k
    assert got["delta_bh"] == pytest.approx(ref["delta_bh"], abs=1e-3)
    assert got["dip_deg"] == pytest.approx(ref["dip_deg"], abs=0.01)
    assert got["roll_diff_deg"] == pytest.approx(ref["roll_diff_deg"], abs=0.01)
    np.testing.assert_allclose(got["shot_errors_deg"], ref["shot_errors_deg"], atol=1e-3, rtol=0)
    assert np.max(np.abs(words(got["coeff_hex"]) - words(ref["coeff_hex"]))) <= 1
    assert got["coeff_hex"][96:] == ref["coeff_hex"][96:]


def options(ref: dict[str, Any]) -> dict[str, Any]:
    return {"algorithm": ref["algorithm"], "groups": ref["policy"],
            "sensor_set": ref.get("sensor_set", 1)}


@pytest.mark.parametrize("path", REFS, ids=lambda p: p.name)
def test_python_api(path: Path) -> None:
    ref = read_json(path)
    shots = distoxcal.load(DATA / ref["input"])
    r = distoxcal.calibrate(shots, **options(ref))
    d = r.to_dict()
    compare(d, ref)
    if "groups" in ref:
        assert d["groups"] == ref["groups"]
    assert d["policy"] == ref["policy"]
    assert d["algorithm"] == ref["algorithm"]
    assert r.coefficients.block.hex() == d["coeff_hex"] and len(r.coefficients.block) == 52


@pytest.mark.parametrize("path", REFS, ids=lambda p: p.name)
def test_command_line(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ref = read_json(path)
    o = options(ref)
    argv = ["calibrate", str(DATA / ref["input"]), "--json", "--algorithm", o["algorithm"],
            "--groups", o["groups"], "--sensor-set", str(o["sensor_set"])]
    code = main(argv)
    # distox1-c's raw G and M frames are mirror images (G and M turn in opposite senses in every
    # group; tests/verdict): its verdict is bad, and exit 4 wins over not converged.
    mirrored = "distox1-c" in ref["input"]
    assert code == (4 if mirrored else 0 if ref["converged"] else 3)
    got = json.loads(capsys.readouterr().out)
    compare(got, ref)
    required = {"algorithm", "policy", "groups", "iterations", "converged", "aG", "bG", "aM",
                "bM", "nL", "coeff_hex", "delta_deg", "delta_stddev_deg", "max_error_deg",
                "delta_bh", "dip_deg", "roll_diff_deg", "shot_errors_deg"}
    assert required <= set(got)


@pytest.mark.parametrize(("name", "delta", "iterations"),
                         [("distox2-a", 0.603272, (43,)), ("distox2-b", 0.6157666, (52, 53))])
def test_pockettopo_figures(name: str, delta: float, iterations: tuple[int, ...]) -> None:
    r = distoxcal.calibrate(DATA / "real" / f"{name}.csv", algorithm="linear", groups="first16")
    assert r.figures.delta_bh == pytest.approx(delta, abs=1e-3)
    assert r.iterations in iterations


def test_distox1_saturated_shots_are_flagged() -> None:
    r = distoxcal.calibrate(DATA / "real/distox1-c.csv", algorithm="linear", groups="four")
    assert np.flatnonzero(r.saturated).tolist() == [20, 35]
    assert r.to_dict()["flags"]["saturated"] == [20, 35]
    assert not r.converged and r.iterations == 200
    assert np.all(np.isfinite(r.coefficients.aG))


def test_installed_command_runs() -> None:
    exe = Path(sys.executable).parent / "distoxcal"
    out = subprocess.run([str(exe), "calibrate", str(DATA / "real/distox2-a.csv"), "--groups",
                          "four", "--algorithm", "linear", "--json"], capture_output=True,
                         text=True, check=True)
    assert json.loads(out.stdout)["iterations"] == 37
