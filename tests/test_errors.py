"""The error taxonomy: every class carries its exit code and HTTP status; _core raises only ours."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from distoxcal import _core, errors
from distoxcal.errors import ArgumentError, DistoxcalError, EngineError, OptionError, ParseError


def _classes() -> list[type[DistoxcalError]]:
    return [c for _, c in inspect.getmembers(errors, inspect.isclass)
            if issubclass(c, DistoxcalError)]


def test_every_class_carries_exit_code_and_http_status() -> None:
    classes = _classes()
    assert len(classes) >= 12
    for c in classes:
        assert isinstance(c.exit_code, int), c
        assert isinstance(c.http_status, int), c
        assert 400 <= c.http_status < 600, c


@pytest.mark.parametrize(("cls", "exit_code", "http"), [
    (DistoxcalError, 1, 422), (EngineError, 1, 422), (errors.TooFewShotsError, 1, 422),
    (errors.DegenerateInputError, 1, 422), (ArgumentError, 2, 400), (OptionError, 2, 422),
    (ParseError, 2, 422), (errors.UnknownFormatError, 2, 422),
])
def test_the_contract(cls: type[DistoxcalError], exit_code: int, http: int) -> None:
    assert (cls.exit_code, cls.http_status) == (exit_code, http)
    e = cls.__new__(cls)
    assert (e.exit_code, e.http_status) == (exit_code, http)


def _arrays(n: int = 16, cols: int = 6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (np.ones((n, cols)), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int8))


@pytest.mark.parametrize("call", [
    lambda: _core.fit(*_arrays(cols=5)),
    lambda: _core.fit(*_arrays(), algorithm="bogus"),
    lambda: _core.fit(*_arrays(), loss="bogus"),
    lambda: _core.fit(*_arrays(), sensor_set=2),
    lambda: _core.assign_groups(*_arrays(), "bogus"),
    lambda: _core.coverage(*_arrays(), "bogus"),
    lambda: _core.coverage(*_arrays(), "calibrated"),
    lambda: _core.diagnostics(np.ones((3, 6)), np.zeros(5)),
    lambda: _core.apply(np.ones((3, 6)), np.zeros(26)),
], ids=["shape", "algorithm", "loss", "sensor_set", "policy", "kind", "no-coefficients",
        "vector", "matrix"])
def test_core_raises_argument_error_not_a_bare_value_error(call: object) -> None:
    with pytest.raises(ArgumentError) as info:
        call()  # type: ignore[operator]
    assert type(info.value) is ArgumentError
    assert info.value.exit_code == 2
    assert isinstance(getattr(info.value, "what", None), str)
