"""The standard design of a calibration, 14 directions x 4 rolls, and where a shot falls in it.

The headings of the design count from the first shot's heading, so any first heading will do:
4 level directions a quarter turn apart, 8 at 45 degrees up and down between them, and straight
up and straight down (any heading). Each direction is shot at 4 rolls a quarter turn apart about
the laser, counted from the roll of the direction's first shot.

Orientations come from G and M in the instrument's frame (x along the laser): calibrated ones
when a running calibration exists, else the raw readings, whose axes are the instrument's within
a few degrees (plenty to tell directions 45 degrees apart).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from distoxcal.standard import ROLLS, STANDARD_DESIGN, VERTICAL_CLINO_DEG

__all__ = [
    "DIRECTIONS",
    "ORDER",
    "RAW_SLOT_DEG",
    "ROLLS",
    "SLOT_DEG",
    "Direction",
    "design_units",
    "nearest_direction",
    "nearest_directions",
    "orientations",
    "roll_slot",
]


SLOT_DEG = 25.0
"""A group whose calibrated direction is farther than this from every direction of the design
fills no slot: the design's directions are 45 degrees apart, so a direction aimed at within
half that (22.5 degrees, and a little more) is taken as meant."""

RAW_SLOT_DEG = 40.0
"""The same for the raw readings, before the running calibration: their directions can be 15
degrees off, so any group is taken as meant for its nearest direction."""


@dataclass(frozen=True)
class Direction:
    """One direction of the design: ``heading`` in degrees from the first shot's (None: straight
    up or down, any heading) and ``clino`` in degrees."""

    index: int
    heading: float | None
    clino: float

    @property
    def words(self) -> str:
        """The direction as a caver says it."""
        if self.heading is None:
            return "straight up" if self.clino > 0 else "straight down"
        if self.clino == 0:
            return f"level, heading {self.heading:.0f} deg from the first shot's"
        way = "up" if self.clino > 0 else "down"
        return (f"{abs(self.clino):.0f} deg {way}, heading {self.heading:.0f} deg from the first "
                "shot's")

    @property
    def kind(self) -> str:
        """``level``, ``up``, ``down``, ``vertical-up`` or ``vertical-down``."""
        if self.heading is None:
            return "vertical-up" if self.clino > 0 else "vertical-down"
        return "level" if self.clino == 0 else ("up" if self.clino > 0 else "down")

    def unit(self, heading0: float) -> np.ndarray:
        """The direction as a unit vector (north, east, up) for a first heading ``heading0``."""
        if self.heading is None:
            return np.array([0.0, 0.0, 1.0 if self.clino > 0 else -1.0])
        az, cl = np.radians(heading0 + self.heading), np.radians(self.clino)
        return np.array([np.cos(cl) * np.cos(az), np.cos(cl) * np.sin(az), np.sin(cl)])


DIRECTIONS: tuple[Direction, ...] = tuple(
    Direction(i, None, 90.0 if cl > 0 else -90.0) if abs(cl) == VERTICAL_CLINO_DEG
    else Direction(i, float(az), float(cl)) for i, (az, cl) in enumerate(STANDARD_DESIGN))
"""The 14 directions of :data:`distoxcal.standard.STANDARD_DESIGN`, in its order (headings from
the first shot's; straight up and down at any heading)."""

ORDER: tuple[int, ...] = (0, 4, 10, 12, 2, 8, 6, 13, 1, 5, 11, 3, 7, 9)
"""The order in which the guidance asks for the directions: the first four (level, 45 up,
45 down on the far side, straight up) already spread over the sphere, so that the running
calibration of the first 16 shots is determined; four level groups alone would not tell the
laser axis's gain."""


def unit_vectors(az_deg: np.ndarray, cl_deg: np.ndarray) -> np.ndarray:
    """Unit vectors (north, east, up) of azimuths and clinos in degrees."""
    az, cl = np.radians(az_deg), np.radians(cl_deg)
    return np.stack([np.cos(cl) * np.cos(az), np.cos(cl) * np.sin(az), np.sin(cl)], axis=-1)


def orientations(gm: np.ndarray) -> dict[str, np.ndarray]:
    """Azimuth, clino and two rolls (degrees) of each shot from G and M in the instrument frame.

    ``roll_g`` is the roll from gravity, ``roll_m`` the roll from the magnetic field (both turn
    with the instrument about the laser, by the same angle); ``weight_g`` and ``weight_m`` say how
    well each is defined (the part of the field across the laser: gravity's vanishes straight up
    and down, where the magnetic roll serves).
    """
    g = gm[:, :3] / np.linalg.norm(gm[:, :3], axis=1, keepdims=True)
    m = gm[:, 3:6] / np.linalg.norm(gm[:, 3:6], axis=1, keepdims=True)
    w = np.cross(m, g)
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    n = np.cross(g, w)
    az = np.degrees(np.arctan2(-w[:, 0], n[:, 0])) % 360.0
    cl = -np.degrees(np.arctan2(g[:, 0], np.hypot(n[:, 0], w[:, 0])))
    return {"azimuth": az, "clino": cl,
            "roll_g": np.degrees(np.arctan2(g[:, 1], g[:, 2])) % 360.0,
            "roll_m": np.degrees(np.arctan2(m[:, 1], m[:, 2])) % 360.0,
            "weight_g": np.hypot(g[:, 1], g[:, 2]), "weight_m": np.hypot(m[:, 1], m[:, 2])}


@functools.lru_cache(maxsize=64)
def design_units(heading0: float) -> np.ndarray:
    """The design's 14 directions as unit vectors (north, east, up), shape (14, 3); read-only
    (kept for the session's first heading, asked for at every update)."""
    u = np.array([d.unit(heading0) for d in DIRECTIONS])
    u.flags.writeable = False
    return u


def nearest_directions(units: np.ndarray, heading0: float, tolerance: float = SLOT_DEG
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The design direction nearest each unit vector (north, east, up), -1 where it is farther
    than ``tolerance`` degrees from every one, and the angle to it in degrees."""
    cos = np.clip(units @ design_units(heading0).T, -1.0, 1.0)
    best = np.argmax(cos, axis=1)
    angle = np.degrees(np.arccos(cos[np.arange(len(units)), best]))
    return np.where(angle <= tolerance, best, -1), angle


def nearest_direction(unit: np.ndarray, heading0: float) -> tuple[int | None, float]:
    """The design direction nearest a unit vector (north, east, up), and the angle to it in
    degrees; None when it is farther than :data:`SLOT_DEG` from every one."""
    best, angle = nearest_directions(np.atleast_2d(unit), heading0)
    return (int(best[0]) if best[0] >= 0 else None), float(angle[0])


def roll_slot(relative_roll: float) -> int:
    """The roll slot (0 to 3) of a roll in degrees from the group's first shot's."""
    return int(np.floor(((relative_roll % 360.0) + 45.0) / 90.0)) % ROLLS


def roll_difference(a: float, b: float) -> float:
    """The angle in degrees from roll ``b`` to roll ``a``, in [0, 360)."""
    return float((a - b) % 360.0)
