"""A bare fit of raw counts: only the coefficients, no bound, no verdict, no result object.

The live guidance refits a session's shots many times per shot (each suspect judged under a
fit without it), where :func:`distoxcal.calibrate` would judge every fit and build a whole
result. :func:`quick_fit` asks the engine for the coefficients alone.

>>> import numpy as np, distoxcal
>>> s = distoxcal.load("tests/data/real/distox2-a.csv")
>>> q = quick_fit(s.raw_f64, s.groups, s.status)
>>> q.converged, round(q.delta_deg, 3) == round(distoxcal.calibrate(
...     s, algorithm="linear", crossval=False).figures.delta_deg, 3)
(True, True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from distoxcal import _core
from distoxcal.coefficients import Coefficients
from distoxcal.errors import OptionError

__all__ = ["QuickFit", "quick_fit"]

_ALGORITHMS = ("linear", "nonlinear", "ml", "ml-nonlinear")


@dataclass(frozen=True)
class QuickFit:
    """The coefficients of a bare fit, whether it converged and its mean error (degrees; None
    where the engine gives none)."""

    coefficients: Coefficients
    converged: bool
    delta_deg: float | None


def quick_fit(raw: npt.ArrayLike, groups: npt.ArrayLike, status: npt.ArrayLike, *,
              algorithm: str = "linear") -> QuickFit:
    """Fit raw counts (n x 6) in ``groups`` with ``status`` (0: in the fit) by ``algorithm``
    (``linear``, ``nonlinear``, ``ml`` or ``ml-nonlinear``), without the bound.

    Raises :class:`distoxcal.errors.DistoxcalError` (or ``ValueError``) where the engine cannot
    fit these shots (too few, a group too small).
    """
    if algorithm not in _ALGORITHMS:
        raise OptionError("algorithm", algorithm, list(_ALGORITHMS))
    d = _core.fit(np.ascontiguousarray(raw, dtype=np.float64),
                  np.ascontiguousarray(groups, dtype=np.int64),
                  np.ascontiguousarray(status, dtype=np.int8), algorithm=algorithm, bound=False)
    delta = d.get("delta_deg")
    return QuickFit(Coefficients.from_vector(d["coefficients"]), bool(d.get("converged", True)),
                    None if delta is None else float(delta))
