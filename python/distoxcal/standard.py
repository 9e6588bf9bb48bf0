"""The standard calibration design, 14 directions x 4 rolls, and what the sensors read in it.

The standard set (``calibration.md`` 2): 4 level directions a quarter turn apart, 4 up and 4
down at 45 degrees between them, straight up and straight down, each shot at 4 rolls a quarter
turn apart. The simulator takes these shots, the verdict measures every design against them
and the guidance asks for them: all three read them here.

>>> len(STANDARD_DESIGN) * ROLLS
56
>>> g, m = sensor_frame(np.zeros(1), np.zeros(1), np.zeros(1), 0.0)
>>> g.round(6).tolist(), m.round(6).tolist()
([[-0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
"""

from __future__ import annotations

import numpy as np

__all__ = ["ROLLS", "ROLL_STEP_DEG", "STANDARD_DESIGN", "VERTICAL_CLINO_DEG", "sensor_frame"]

VERTICAL_CLINO_DEG = 88.0
"""The clino of the straight up and straight down directions as a caver points them: within a
couple of degrees of vertical (at exactly 90 the azimuth is not defined, and nobody holds it
there)."""

STANDARD_DESIGN: tuple[tuple[float, float], ...] = (
    (0, 0), (90, 0), (180, 0), (270, 0),
    (45, 45), (135, 45), (225, 45), (315, 45),
    (45, -45), (135, -45), (225, -45), (315, -45),
    (0, VERTICAL_CLINO_DEG), (0, -VERTICAL_CLINO_DEG),
)
"""The 14 directions (azimuth, clino in degrees) of the standard design, in this order: level,
up, down, straight up, straight down."""

ROLLS = 4
"""Shots per direction of the standard design, each at its own roll."""

ROLL_STEP_DEG = 360.0 / ROLLS
"""The turn about the laser between a direction's shots: a quarter turn."""


def sensor_frame(az: np.ndarray, cl: np.ndarray, roll: np.ndarray,
                 dip: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit g and m in the device frame for orientations (azimuth, clino, roll in radians) in
    a field of dip ``dip`` (radians), ``calibration.md`` 4.5: what a perfect instrument reads."""
    sc, cc = np.sin(cl), np.cos(cl)
    sr, cr = np.sin(roll), np.cos(roll)
    g = np.stack([-sc, sr * cc, cr * cc], axis=1)
    sd, cd = np.sin(dip), np.cos(dip)
    w = np.stack([np.cos(az) * cd, -np.sin(az) * cd, np.full_like(az, sd)], axis=1)
    y = np.stack([cc * w[:, 0] - sc * w[:, 2], w[:, 1], sc * w[:, 0] + cc * w[:, 2]], axis=1)
    m = np.stack([y[:, 0], cr * y[:, 1] + sr * y[:, 2], -sr * y[:, 1] + cr * y[:, 2]], axis=1)
    return g, m
