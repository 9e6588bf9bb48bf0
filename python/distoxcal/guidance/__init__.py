"""Live guidance of a calibration session, from the shots themselves.

Each arriving shot is placed in the standard design (14 directions x 4 rolls), checked against
its group and the rest (a shot that moved, a skipped or doubled roll, a shot near iron), and from
16 shots on fitted with the others, with the fit's Cramér-Rao bound: what to shoot next, and
when the shots are enough (:class:`Guide`, :data:`DEFAULT_TARGET`). Pure: it knows no store, no
instrument and no front end; the instrument service and both front ends call it.
"""

from distoxcal.guidance.design import DIRECTIONS, ORDER, ROLLS, Direction
from distoxcal.guidance.session import (
    DEFAULT_TARGET,
    DOUBLED_ROLL_DEG,
    FIELD_ANGLE_DEG,
    FIELD_STRENGTH,
    FIT_FROM,
    MIN_CONSISTENT_GROUPS,
    MOVED_DEG,
    FitStatus,
    GroupStatus,
    Guide,
    NextShot,
    Placement,
    Problem,
    StopStatus,
    Update,
)

__all__ = [
    "DEFAULT_TARGET",
    "DIRECTIONS",
    "DOUBLED_ROLL_DEG",
    "FIELD_ANGLE_DEG",
    "FIELD_STRENGTH",
    "FIT_FROM",
    "MIN_CONSISTENT_GROUPS",
    "MOVED_DEG",
    "ORDER",
    "ROLLS",
    "Direction",
    "FitStatus",
    "GroupStatus",
    "Guide",
    "NextShot",
    "Placement",
    "Problem",
    "StopStatus",
    "Update",
]
