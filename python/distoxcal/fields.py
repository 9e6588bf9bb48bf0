"""The two fields a reading holds: the angle between G and M, one formula for every check.

The Earth's field makes a fixed angle with the vertical wherever the instrument is held (90
degrees plus the dip), so the angle between a reading's G and M, calibrated, is the same for
every shot of a calibration. A shot whose angle is off was taken near iron, or moved while it
was read. The guide, the verdict and the benchmarks judge it with :func:`gm_angle`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["cross", "gm_angle", "unit_angle_deg"]


def gm_angle(fields: npt.ArrayLike) -> np.ndarray:
    """The angle between G and M (degrees) of each row ``gx gy gz mx my mz`` (raw or
    calibrated); NaN where a field is zero or not a number.

    >>> gm_angle([[1, 0, 0, 0, 2, 0], [0, 0, 1, 0, 1, 1], [0, 0, 0, 1, 0, 0]]).round(6).tolist()
    [90.0, 45.0, nan]
    """
    f = np.asarray(fields, dtype=np.float64)
    g, m = f[:, :3], f[:, 3:6]
    norms = np.linalg.norm(g, axis=1) * np.linalg.norm(m, axis=1)
    ok = np.isfinite(norms) & (norms > 0)
    cos = np.einsum("ij,ij->i", g, m) / np.where(ok, norms, 1.0)
    out: np.ndarray = np.where(ok, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))), np.nan)
    return out


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of two (n, 3) arrays (numpy's is slow on small arrays)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def unit_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The angle (degrees) between rows of two (n, 3) arrays of unit vectors, from the dot and
    the cross product together: accurate for the tiny angles of a small change too.

    >>> unit_angle_deg(np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]])).tolist()
    [90.0]
    """
    cos = np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)
    sin = np.linalg.norm(cross(a, b), axis=-1)
    out: np.ndarray = np.degrees(np.arctan2(sin, cos))
    return out
