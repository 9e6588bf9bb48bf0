"""distoxcal: calibration workbench for DistoX-family cave-survey instruments.

>>> import distoxcal
>>> shots = distoxcal.load("tests/data/real/distox2-a.csv")
>>> r = distoxcal.calibrate(shots, algorithm="linear", groups="four")
>>> r.converged, len(r.coefficients.block)
(True, 52)
"""

from distoxcal import errors
from distoxcal._version import __version__
from distoxcal.axes import Axes
from distoxcal.calibrate import ALGORITHMS, POLICIES, calibrate, calibrate_sets, cross_validate
from distoxcal.errors import DistoxcalError, DistoxcalWarning, OptionError, ParseError
from distoxcal.io import load, save
from distoxcal.result import CalibrationResult
from distoxcal.shots import Shots
from distoxcal.simulate import Simulation, simulate
from distoxcal.targets import TargetCheck, Targets, check_targets

__all__ = [
    "ALGORITHMS",
    "POLICIES",
    "Axes",
    "CalibrationResult",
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
    "check_targets",
    "cross_validate",
    "errors",
    "load",
    "save",
    "simulate",
]
