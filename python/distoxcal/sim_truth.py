"""The truth of a simulated instrument: its true calibration, the map from unit fields to raw
counts and back, and the draw of one from ``beyond.md`` 4's model.

:mod:`distoxcal.simulate` and :mod:`distoxcal.sim_change` both build on it.

>>> t = _truth(np.random.default_rng(1), 0.0)
>>> raw = t.raw(np.array([[0.0, 0.0, 1.0]]), np.array([[0.5, 0.0, 0.866]]))
>>> np.allclose(t.fields(raw), [[0.0, 0.0, 1.0, 0.5, 0.0, 0.866]])
True
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

__all__ = ["FV", "Truth"]

FV = 24000.0
"""Raw counts of a unit field (``calibration.md`` 3's scale)."""


@dataclass(frozen=True)
class Truth:
    """The true calibration of one sensor set, in ``calibration.md`` 3's convention.

    The dip is in degrees.
    """

    aG: np.ndarray  # noqa: N815
    bG: np.ndarray  # noqa: N815
    aM: np.ndarray  # noqa: N815
    bM: np.ndarray  # noqa: N815
    nL: np.ndarray  # noqa: N815
    dip: float

    def to_dict(self) -> dict[str, Any]:
        """The truth as plain lists."""
        return {"aG": self.aG.tolist(), "bG": self.bG.tolist(), "aM": self.aM.tolist(),
                "bM": self.bM.tolist(), "nL": self.nL.tolist(), "dip": self.dip}

    def raw(self, g_unit: np.ndarray, m_unit: np.ndarray) -> np.ndarray:
        """Raw counts (n, 6) that this calibration maps to the unit vectors given."""
        u = np.linalg.solve(self.aG, (g_unit - self.bG).T).T
        n = self.nL
        q = u + 0.5 * n
        with np.errstate(divide="ignore", invalid="ignore"):
            g = 2.0 * q / (1.0 + np.sqrt(np.maximum(1.0 + 4.0 * n * q, 0.0)))
        m = np.linalg.solve(self.aM, (m_unit - self.bM).T).T
        out: np.ndarray = np.hstack([g, m]) * FV
        return out

    def fields(self, raw: np.ndarray) -> np.ndarray:
        """The true calibrated fields (n, 6) of raw counts: the inverse of :meth:`raw`, so
        noisy counts give the fields an instrument's perfect calibration would (unit vectors
        but for the noise). What a check knowing the truth judges a shot by."""
        r = np.atleast_2d(np.asarray(raw, dtype=np.float64)) / FV
        g, m = r[:, :3], r[:, 3:6]
        u = g + self.nL * g * g - 0.5 * self.nL
        out: np.ndarray = np.hstack([(self.aG @ u.T).T + self.bG, (self.aM @ m.T).T + self.bM])
        return out


def _truth(rng: np.random.Generator, nl: float) -> Truth:
    a_g = 1.72 * np.eye(3) + np.diag(rng.normal(0, 0.02, 3))
    off = rng.normal(0, 0.01, (3, 3))
    np.fill_diagonal(off, 0)
    a_g += off
    a_g[2, 1] = a_g[1, 2]
    a_m = 1.28 * rng.uniform(0.9, 1.1) * np.eye(3) + rng.normal(0, 0.03, (3, 3))
    return Truth(aG=a_g, bG=rng.normal(0, 0.05, 3), aM=a_m, bM=rng.normal(0, 0.05, 3),
                 nL=rng.normal(0, nl, 3) if nl > 0 else np.zeros(3),
                 dip=float(rng.uniform(45, 70)))


def _second_truth(rng: np.random.Generator, first: Truth, nl: float) -> Truth:
    """The second sensor set's truth of an instrument with two (a Cavway X1): sensors of their
    own, in the same site's field as the first (one dip, as both read one Earth)."""
    return replace(_truth(rng, nl), dip=first.dip)
