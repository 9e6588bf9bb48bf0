"""The binding's result classes are what ``_core.pyi`` says, value by value.

stubtest (``make lint``) checks that the stub and the compiled classes name the same attributes;
it cannot see what the attributes hold. Here every attribute of a real result of each engine
function is checked against the type the stub gives it, nested results included, and
``_asdict()`` against the attributes. Data: the real set distox2-a and the project's survey
check file.
"""

from __future__ import annotations

import ast
import types
import typing
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

import distoxcal
from distoxcal import _core
from distoxcal.io.survey import read_survey

DATA = Path(__file__).parent / "data"
STUB = Path(_core.__file__).with_name("_core.pyi")


def stub_types() -> dict[str, dict[str, Any]]:
    """The stub's result classes: each property's name and type, evaluated."""
    tree = ast.parse(STUB.read_text())
    ns: dict[str, Any] = {"np": np, "npt": npt, "Any": Any, **vars(_core)}
    ns["_F64"] = npt.NDArray[np.float64]
    out: dict[str, dict[str, Any]] = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef) and hasattr(getattr(_core, node.name), "_asdict"):
            out[node.name] = {f.name: eval(ast.unparse(f.returns), ns)
                              for f in node.body if isinstance(f, ast.FunctionDef)
                              and any(ast.unparse(d) == "property" for d in f.decorator_list)
                              and f.returns is not None}
    return out


TYPES = stub_types()


def check(value: Any, tp: Any, where: str) -> None:
    """Fails unless ``value`` is of the stub's type ``tp`` (checking nested results too)."""
    origin = typing.get_origin(tp)
    if origin in (types.UnionType, typing.Union):
        errors = []
        for t in typing.get_args(tp):
            try:
                check(value, t, where)
                return
            except AssertionError as e:
                errors.append(str(e))
        raise AssertionError(f"{where}: {value!r} is none of {tp}: {errors}")
    if tp is type(None):
        assert value is None, where
    elif origin is list:
        assert isinstance(value, list), f"{where}: {type(value)} is not a list"
        (item,) = typing.get_args(tp)
        for i, v in enumerate(value):
            check(v, item, f"{where}[{i}]")
    elif origin is np.ndarray:
        assert isinstance(value, np.ndarray), f"{where}: {type(value)} is not an array"
        dtype = typing.get_args(typing.get_args(tp)[1])[0]
        assert value.dtype == np.dtype(dtype), f"{where}: dtype {value.dtype}, not {dtype}"
    elif tp is float:
        assert type(value) is float, f"{where}: {type(value)} is not float"
    elif tp is int:
        assert type(value) is int, f"{where}: {type(value)} is not int"
    else:
        assert type(value) is tp, f"{where}: {type(value)} is not {tp}"
        if tp.__name__ in TYPES:
            check_record(value)


def check_record(obj: Any) -> None:
    """Every attribute the stub gives ``obj``'s class holds a value of its type."""
    name = type(obj).__name__
    fields = TYPES[name]
    assert fields, name
    for attr, tp in fields.items():
        check(getattr(obj, attr), tp, f"{name}.{attr}")
    assert set(obj._asdict()) == {a.rstrip("_") for a in fields}, name
    assert repr(obj).startswith(f"{name}(")


@pytest.fixture(scope="module")
def shots() -> distoxcal.Shots:
    s = distoxcal.load(DATA / "real" / "distox2-a.csv")
    return s.with_groups(distoxcal.calibrate(s, algorithm="linear", groups="four").groups)


@pytest.mark.parametrize(("algorithm", "crossval"),
                         [("linear", True), ("min", False), ("ml", False)])
def test_a_fit_is_what_the_stub_says(shots: distoxcal.Shots, algorithm: str,
                                     crossval: bool) -> None:
    d = _core.fit(shots.raw_f64, shots.groups, shots.status, algorithm=algorithm,
                  crossval=crossval, bound=algorithm == "ml")
    check_record(d)
    assert (d.min is not None) == (algorithm == "min")
    assert (d.ml is not None) == (algorithm == "ml")
    assert (d.logo is not None) == crossval


def test_a_failed_crossval_is_what_the_stub_says(shots: distoxcal.Shots) -> None:
    g = np.ones(len(shots), dtype=np.int64)  # one group: none to leave out
    d = _core.fit(shots.raw_f64, g, shots.status, crossval=True)
    check_record(d)
    assert isinstance(d.crossval_error, str) and d.logo is None


def test_validation_and_diagnostics_are_what_the_stub_says(shots: distoxcal.Shots) -> None:
    r = distoxcal.calibrate(shots, algorithm="linear", groups="file")
    c = r.coefficients.vector
    a = (shots.raw_f64, shots.groups, shots.status)
    check_record(_core.validate(a, c, a, c))
    check_record(_core.diagnostics(shots.raw_f64, c))
    legs = [f"L{i // 8}" for i in range(len(shots))]
    back = [i % 8 >= 6 for i in range(len(shots))]
    raw = _core.raw_check(shots.raw_f64, shots.status, legs, back, c)
    check_record(raw)
    assert raw.legs and any(leg.back_deg is not None for leg in raw.legs)


def test_a_survey_check_is_what_the_stub_says() -> None:
    s = read_survey(DATA / "checks" / "survey-bad.csv")
    d = _core.check_survey(list(s.from_), list(s.to), s.length.tolist(), s.azimuth.tolist(),
                           s.clino.tolist())
    check_record(d)
    assert d.legs and d.triangles
    assert d.legs[0]._asdict()["from"] == "A"


def test_the_default_options_give_what_they_give_spelt_out(shots: distoxcal.Shots) -> None:
    # calibrate passes the engine no options when they are the defaults: the same result as
    # with every option given (an np.int64 iteration limit takes the path that gives them).
    for algorithm in ("linear", "nonlinear", "min", "ml"):
        quick = distoxcal.calibrate(shots, algorithm=algorithm, groups="file")
        spelt = distoxcal.calibrate(shots, algorithm=algorithm, groups="file",
                                    max_iterations=np.int64(200))
        assert quick == spelt, algorithm
        assert quick.to_dict() == spelt.to_dict()
