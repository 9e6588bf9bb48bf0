"""Beyond Heeb: the min algorithm's optimum, the robust fit's outliers and bound, auto."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import least_squares

import distoxcal
from distoxcal import _core
from distoxcal.simulate import simulate

from .conftest import DATA, read_json, reference_files

MIN_REFS = reference_files("min")


def e_numpy(shots: distoxcal.Shots, groups: np.ndarray, c: dict[str, np.ndarray], d: float,
            beta: float = 3.0, gamma: float = 0.05) -> float:
    """TopoDroid's error function E (calibration.md 3.2), group terms over the real groups,
    written here independently of the engine."""
    use = (shots.status == 0) & (groups >= 0)
    g = shots.raw[use] / 24000.0
    m = shots.raw[use][:, 3:] / 24000.0
    g = g[:, :3]
    big_g = g @ np.asarray(c["aG"]).T + c["bG"]
    big_m = m @ np.asarray(c["aM"]).T + c["bM"]
    n = len(g)
    e = np.sum((np.sum(big_g**2, 1) - 1) ** 2 + (np.sum(big_m**2, 1) - 1) ** 2
               + beta * (np.sum(big_g * big_m, 1) - d) ** 2) / n
    gu = groups[use]
    q = 0.0
    start = 0
    # contiguous runs of one positive group number (groups here are never interleaved)
    while start < n:
        end = start
        while end < n and gu[end] == gu[start]:
            end += 1
        if gu[start] > 0:
            for v in (big_g[start:end, 0], big_m[start:end, 0]):
                q += np.sum((v.mean() - v) ** 2)
        start = end
    return float(e + gamma * q / n)


def _scaled(c: dict[str, np.ndarray], sizes: tuple[float, float]) -> dict[str, np.ndarray]:
    """``c`` with its matrices and offsets scaled so that the matrices' norms are ``sizes``:
    the same directions, a point that meets the min algorithm's constraint."""
    kg, km = sizes[0] / np.linalg.norm(c["aG"]), sizes[1] / np.linalg.norm(c["aM"])
    return {"aG": c["aG"] * kg, "bG": c["bG"] * kg, "aM": c["aM"] * km, "bM": c["bM"] * km}


@pytest.mark.parametrize("path", MIN_REFS, ids=lambda p: p.name)
def test_min_reaches_a_true_minimum(path: Path) -> None:
    # E is minimised with each matrix's size fixed by the readings (README: the zero matrices
    # make E vanish whatever the shots): ||aG|| = sqrt(3) / (RMS of |g - mean g|), aM alike.
    ref = read_json(path)
    shots = distoxcal.load(DATA / ref["input"])
    r = distoxcal.calibrate(shots, algorithm="min", groups=ref["policy"])
    assert r.converged and r.min.objective is not None and r.min.gradient_max is not None
    g = r.groups
    c = r.coefficients
    use = shots.status == 0
    spread = [np.sqrt(np.mean(np.sum((x - x.mean(0)) ** 2, 1)))
              for x in (shots.raw[use][:, :3] / 24000.0, shots.raw[use][:, 3:] / 24000.0)]
    sizes = (float(np.sqrt(3) / spread[0]), float(np.sqrt(3) / spread[1]))
    np.testing.assert_allclose([np.linalg.norm(c.aG), np.linalg.norm(c.aM)], sizes, rtol=1e-12)
    d = float(np.sin(np.radians(r.figures.dip_deg)))
    p = _core.min_params(c.vector, d)
    # the gradient of E vanishes, relative to E and the parameters' size
    assert r.min.gradient_max * np.abs(p).max() / r.min.objective < 1e-8

    def e(q: np.ndarray) -> np.ndarray:
        out: np.ndarray = _core.min_residuals(shots.raw_f64, g, shots.status, q)
        return out

    # another minimiser started there finds nothing lower under the same constraint
    res = e(p)
    e0 = float(res @ res)
    assert e0 == pytest.approx(r.min.objective, rel=1e-12)
    out = least_squares(e, p, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert (e0 - float(out.fun @ out.fun)) / e0 < 1e-9
    # nor from a start off the minimum
    rng = np.random.default_rng(1)
    out = least_squares(e, p + rng.normal(0, 1e-3, p.shape), method="lm", xtol=1e-15,
                        ftol=1e-15, gtol=1e-15)
    assert float(out.fun @ out.fun) >= e0 * (1 - 1e-9)
    # the engine's residuals are E as written independently here
    ours = {k: getattr(c, k) for k in ("aG", "bG", "aM", "bM")}
    assert e_numpy(shots, g, ours, d) == pytest.approx(e0, rel=1e-9)
    # and E is no larger than at TopoDroid's own min result brought to the same scale
    td = _scaled({k: np.asarray(ref[k]) for k in ("aG", "bG", "aM", "bM")}, sizes)
    big_g = shots.raw[use][:, :3] / 24000.0 @ td["aG"].T + td["bG"]
    big_m = shots.raw[use][:, 3:] / 24000.0 @ td["aM"].T + td["bM"]
    d_td = float(np.mean(np.sum(big_g * big_m, 1)))
    assert e0 <= e_numpy(shots, g, td, d_td)


@pytest.mark.parametrize("name", ["distox1-c-first20.csv", "random-readings.csv"])
def test_min_does_not_collapse_to_zero_matrices(name: str) -> None:
    # issue 13 defect 3: min zeroed the matrices and reported 0.000 deg, "converged"
    shots = distoxcal.load(DATA / "repro" / name)
    r = distoxcal.calibrate(shots, algorithm="min")
    c = r.coefficients
    use = shots.status == 0
    for a, x in ((c.aG, shots.raw[use][:, :3]), (c.aM, shots.raw[use][:, 3:])):
        x = x / 24000.0
        size = np.sqrt(3) / np.sqrt(np.mean(np.sum((x - x.mean(0)) ** 2, 1)))
        assert np.linalg.norm(a) == pytest.approx(size, rel=1e-12)
    # these shots cannot be calibrated well: E and the errors say so instead of 0.000
    assert r.min.objective is not None and r.min.objective > 0.1
    f = r.figures
    assert f.delta_deg is not None and f.delta_deg > 1.0 and f.max_error_deg > 5.0


def test_min_weights_are_options() -> None:
    s = distoxcal.load(DATA / "real/distox2-a.csv")
    a = distoxcal.calibrate(s, algorithm="min", beta=3.0, gamma=0.05)
    b = distoxcal.calibrate(s, algorithm="min", beta=1.0, gamma=0.5)
    assert a.coefficients.block != b.coefficients.block
    assert b.settings == {"nonlinear": False, "beta": 1.0, "gamma": 0.5}


def test_ml_names_exactly_the_disturbed_shots() -> None:
    truth = read_json(DATA / "synthetic/outliers/truth.json")
    r = distoxcal.calibrate(DATA / "synthetic/outliers/calib.csv", algorithm="ml")
    assert list(r.ml.outliers or ()) == truth["outlier_shots"] == [2, 34]
    assert r.ml.weights is not None and all(r.ml.weights[i] < 0.3 for i in (2, 34))
    d = r.to_dict()  # --json and the web: the outliers' own weights beside all the weights
    assert d["outlier_weights"] == [d["weights"][2], d["weights"][34]]
    d = r.to_dict()
    assert d["outliers"] == [2, 34]
    assert d["bound_rms_deg"] > 0 and d["bound_max_deg"] >= d["bound_rms_deg"]
    assert len(d["weights"]) == 56


@pytest.mark.parametrize("name", ["clean", "noisy", "nonlinear", "two-sensors"])
def test_ml_names_none_on_clean_data(name: str) -> None:
    r = distoxcal.calibrate(DATA / f"synthetic/{name}/calib.csv", algorithm="ml",
                            nonlinear=name == "nonlinear")
    assert r.ml.outliers == ()


def test_ml_beats_heeb_with_outliers() -> None:
    shots = distoxcal.load(DATA / "synthetic/outliers/calib.csv")
    rows = np.loadtxt(DATA / "synthetic/outliers/test.csv", delimiter=",", skiprows=1)

    def err(r: distoxcal.CalibrationResult) -> float:
        a = np.radians(r.angles(rows[:, :6])[:, :2])
        t = np.radians(rows[:, 6:8])
        u = np.stack([np.cos(a[:, 1]) * np.cos(a[:, 0]), np.cos(a[:, 1]) * np.sin(a[:, 0]),
                      np.sin(a[:, 1])], 1)
        v = np.stack([np.cos(t[:, 1]) * np.cos(t[:, 0]), np.cos(t[:, 1]) * np.sin(t[:, 0]),
                      np.sin(t[:, 1])], 1)
        return float(np.degrees(np.sqrt(np.mean(np.arccos(np.clip(np.sum(u * v, 1), -1, 1))**2))))

    heeb = err(distoxcal.calibrate(shots, algorithm="linear"))
    ml = err(distoxcal.calibrate(shots, algorithm="ml"))
    assert ml < 0.5 * heeb


def test_bound_matches_the_scatter_of_simulated_calibrations() -> None:
    truth = simulate(1000).truth
    scores, bounds = [], []
    for seed in range(200):
        sim = simulate(seed, truth=truth)
        r = distoxcal.calibrate(sim.shots, algorithm="ml")
        scores.append(sim.score(r.angles(sim.test_raw)))
        assert r.ml.bound_rms_deg is not None
        bounds.append(r.ml.bound_rms_deg)
    scatter = float(np.sqrt(np.mean(np.square(scores))))
    bound = float(np.sqrt(np.mean(np.square(bounds))))
    assert abs(scatter / bound - 1) < 0.15, (scatter, bound)


def test_auto_respects_the_instrument() -> None:
    s = distoxcal.load(DATA / "synthetic/nonlinear/calib.csv")
    a3 = distoxcal.calibrate(s, family="a3")
    assert a3.choice is not None and "A3 takes linear coefficients only" in a3.choice
    assert a3.candidates is not None and set(a3.candidates) == {"linear", "ml"}
    assert not a3.coefficients.nonlinear
    old = distoxcal.calibrate(s, family="x310", firmware="2.2")
    assert set(old.candidates or {}) == {"linear", "ml"} and "2.2 lacks" in (old.choice or "")
    new = distoxcal.calibrate(s, family="x310", firmware="2.4")
    assert set(new.candidates or {}) == {"linear", "ml", "nonlinear", "ml-nonlinear"}
    # the set has a real quadratic term: a non-linear variant wins when allowed
    assert new.coefficients.nonlinear and new.crossval is not None
    ble = distoxcal.calibrate(s, family="ble")
    assert ble.coefficients.nonlinear
    free = distoxcal.calibrate(s, allow_nonlinear=True)
    assert free.coefficients.nonlinear and "--allow-nonlinear" in (free.choice or "")
    best = min(v["crossval"]["rms_deg"] for v in (new.candidates or {}).values())
    assert new.crossval["rms_deg"] <= best * 1.02


def test_nonlinear_on_an_instrument_without_it_warns() -> None:
    s = distoxcal.load(DATA / "real/distox2-a.csv")
    r = distoxcal.calibrate(s, algorithm="nonlinear", family="x310", firmware="2.1")
    assert any("lacks non-linear" in w for w in r.warnings), r.warnings


def test_crossval_option_gives_the_honest_figures() -> None:
    r = distoxcal.calibrate(DATA / "real/distox2-a.csv", algorithm="linear", crossval=True)
    assert r.crossval is not None
    assert r.crossval.in_sample["rms_deg"] == pytest.approx(0.478, abs=0.002)
    assert r.crossval["rms_deg"] == pytest.approx(0.552, abs=0.002)
    assert r.crossval["max_deg"] == pytest.approx(1.174, abs=0.002)


def test_simulator_files(tmp_path: Path) -> None:
    from distoxcal.cli.main import main

    assert main(["simulate", str(tmp_path / "a"), "--seed", "5", "--outliers", "2",
                 "--point", "0.3", "--two-sensors"]) == 0
    assert main(["simulate", str(tmp_path / "b"), "--seed", "5", "--outliers", "2",
                 "--point", "0.3", "--two-sensors"]) == 0
    for f in ("calib.csv", "truth.json", "test.csv"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    t = read_json(tmp_path / "a/truth.json")
    assert set(read_json(DATA / "synthetic/two-sensors/truth.json")) == set(t)
    assert len(t["outlier_shots"]) == 2 and t["seed"] == 5 and t["point"] == 0.3
    s = distoxcal.load(tmp_path / "a/calib.csv")
    assert len(s) == 56 and s.raw2 is not None
    head = (tmp_path / "a/test.csv").read_text().splitlines()
    assert head[0] == "gx,gy,gz,mx,my,mz,azimuth,clino,roll" and len(head) == 401
    r = distoxcal.calibrate(s, algorithm="ml")
    assert sorted(r.ml.outliers or ()) == t["outlier_shots"]


def test_simulator_designs() -> None:
    sim = simulate(3, directions=20, rolls=6, sigma_g=0, sigma_m=0)
    assert len(sim.shots) == 120 and sim.shots.groups.max() == 20
    r = distoxcal.calibrate(sim.shots, algorithm="linear")
    assert sim.score(r.angles(sim.test_raw)) < 0.01
    nl = simulate(4, nl=0.03)
    assert np.any(nl.truth.nL != 0)
    with pytest.raises(distoxcal.OptionError):
        simulate(1, rolls=0)


@pytest.mark.parametrize("algorithm", distoxcal.ALGORITHMS)
def test_g_parallel_to_m_is_refused_not_converged(algorithm: str) -> None:
    # issue 13 defect 2: NaN coefficients were "converged" and written as an all-zero block
    shots = distoxcal.load(DATA / "repro/g-equals-m.csv")
    with pytest.raises(distoxcal.errors.DegenerateInputError, match="G is parallel to M") as e:
        distoxcal.calibrate(shots, algorithm=algorithm)
    assert e.value.exit_code == 1 and e.value.http_status == 422


def test_a_non_finite_result_is_never_converged_and_its_json_is_strict() -> None:
    r = distoxcal.calibrate(DATA / "real/distox2-a.csv", algorithm="linear")
    d = r.to_dict()
    d["aG"][1][1] = float("nan")
    d["dip_deg"] = float("inf")
    bad = distoxcal.CalibrationResult.from_dict(d)
    assert not bad.converged
    back = json.loads(bad.to_json(allow_nan=False))
    assert back["aG"][1][1] is None and back["dip_deg"] is None and not back["converged"]
    assert json.loads(r.to_json(allow_nan=False))["converged"]


@given(st.integers(0, 10_000), st.floats(0.0, 0.05))
def test_truth_fields_invert_the_raw_counts(seed: int, nl: float) -> None:
    # A round trip through the simulator's own model: the fields a perfect calibration gives
    # of the counts the truth makes from unit fields are those unit fields, non-linearity too.
    from distoxcal.simulate import _rot, _truth

    rng = np.random.default_rng(seed)
    truth = _truth(rng, nl)
    n = 20
    g, m = _rot(rng.uniform(0, 2 * np.pi, n), np.arcsin(rng.uniform(-1, 1, n)),
                rng.uniform(0, 2 * np.pi, n), np.radians(truth.dip))
    back = truth.fields(truth.raw(g, m))
    np.testing.assert_allclose(back, np.hstack([g, m]), atol=1e-9)
