"""distoxcal: calibration workbench for DistoX-family cave-survey instruments.

>>> import distoxcal
>>> shots = distoxcal.load("tests/data/real/distox2-a.csv")
>>> r = distoxcal.calibrate(shots, algorithm="linear", groups="four")
>>> r.converged, len(r.coefficients.block)
(True, 52)
"""

import sys as _sys
import types as _types
from typing import TYPE_CHECKING as _TYPE_CHECKING
from typing import Any as _Any

from distoxcal._version import __version__

if _TYPE_CHECKING:
    from distoxcal import errors
    from distoxcal.axes import Axes
    from distoxcal.calibrate import (
        ALGORITHMS,
        POLICIES,
        calibrate,
        calibrate_sets,
        cross_validate,
    )
    from distoxcal.check_basis import CheckBasis, check_basis
    from distoxcal.errors import DistoxcalError, DistoxcalWarning, OptionError, ParseError
    from distoxcal.instrument_check import CheckAngles, CheckResult, judge_check
    from distoxcal.io import load, save
    from distoxcal.result import CalibrationResult
    from distoxcal.shots import Shots
    from distoxcal.simulate import Simulation, simulate
    from distoxcal.targets import TargetCheck, Targets, check_targets

#: Where each name of the API lives: imported when first used, so that ``import distoxcal``
#: (and every command, ``distoxcal --help`` among them) pays only for what it uses.
_HOMES = {
    "errors": "distoxcal.errors", "Axes": "distoxcal.axes",
    "ALGORITHMS": "distoxcal.calibrate", "POLICIES": "distoxcal.calibrate",
    "calibrate": "distoxcal.calibrate", "calibrate_sets": "distoxcal.calibrate",
    "cross_validate": "distoxcal.calibrate",
    "DistoxcalError": "distoxcal.errors", "DistoxcalWarning": "distoxcal.errors",
    "OptionError": "distoxcal.errors", "ParseError": "distoxcal.errors",
    "load": "distoxcal.io", "save": "distoxcal.io", "CalibrationResult": "distoxcal.result",
    "Shots": "distoxcal.shots", "Simulation": "distoxcal.simulate",
    "simulate": "distoxcal.simulate", "TargetCheck": "distoxcal.targets",
    "Targets": "distoxcal.targets", "check_targets": "distoxcal.targets",
    "CheckBasis": "distoxcal.check_basis", "check_basis": "distoxcal.check_basis",
    "CheckAngles": "distoxcal.instrument_check", "CheckResult": "distoxcal.instrument_check",
    "judge_check": "distoxcal.instrument_check",
}


if not _TYPE_CHECKING:  # for mypy, the names are the imports above

    def __getattr__(name: str) -> _Any:
        home = _HOMES.get(name)
        if home is None:
            raise AttributeError(f"module 'distoxcal' has no attribute {name!r}")
        import importlib

        module = importlib.import_module(home)
        value = module if name == "errors" else getattr(module, name)
        globals()[name] = value
        return value


def __dir__() -> list[str]:
    return sorted({*__all__, *(k for k in globals() if k.startswith("__"))})


_SHADOWED = ("calibrate", "simulate", "check_basis")


class _Package(_types.ModuleType):
    """The package, whose ``calibrate``, ``simulate`` and ``check_basis`` stay the API's
    functions when their modules (``distoxcal.calibrate``, ...) are imported: the import system
    binds a submodule on its package, which the eager imports used to undo."""

    def __setattr__(self, name: str, value: _Any) -> None:
        if name in _SHADOWED and isinstance(value, _types.ModuleType):
            return
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package


__all__ = [
    "ALGORITHMS",
    "POLICIES",
    "Axes",
    "CalibrationResult",
    "CheckAngles",
    "CheckBasis",
    "CheckResult",
    "DistoxcalError",
    "DistoxcalWarning",
    "OptionError",
    "ParseError",
    "Shots",
    "Simulation",
    "TargetCheck",
    "Targets",
    "__version__",
    "calibrate",
    "calibrate_sets",
    "check_basis",
    "check_targets",
    "cross_validate",
    "errors",
    "judge_check",
    "load",
    "save",
    "simulate",
]
