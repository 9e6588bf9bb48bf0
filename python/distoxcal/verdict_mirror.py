"""Mirrored sensor axes: one raw axis of one sensor reversed, or two swapped.

A calibration of mirrored frames can have a small error and still turn directions tens of
degrees. These tests see it from the raw shots alone (:func:`turn_agreement`,
:func:`angle_consistency`) and from a fit (:func:`frame_rotation_deg`), and name the ``--axes``
changes that would undo it (:func:`axis_fixes`). Each limit says why it is where it is.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from distoxcal.axes import AXIS_NAMES as AXES
from distoxcal.fields import cross

if TYPE_CHECKING:
    from distoxcal.shots import Shots

__all__ = ["ANGLE_LIMIT", "BAD_ROTATION_DEG", "MIRROR_LIMIT", "angle_consistency", "axis_fixes",
           "frame_rotation_deg", "mirrored_raw", "turn_agreement"]

MIRROR_LIMIT = 0.0
"""Agreement of the senses in which G and M turn within roll groups below which the frames are
mirrored. It runs from -1 (always opposite) to +1 (always alike); every real set here scores above
0.99 and every mirrored one below -0.99, so the sign alone decides with a margin of about 1."""

ANGLE_LIMIT = 4.0
"""Spread of the raw G-M angle over the least spread a mirroring change gives, above which the
frames are mirrored (:func:`angle_consistency`). A reversed axis scatters the raw angle by tens of
degrees, and undoing it steadies it six-fold or more in every simulated mirrored set; the real
sets here stay under 1.2 (the SAP sets, whose raw frames are farthest from calibrated, highest)
and level-only designs, where one axis barely moves, under 3."""

BAD_ROTATION_DEG = 135.0
"""A fit that turns one sensor's frame more than this against the other's has compensated a
reversed axis by turning gravity upside down (the dip then changes sign). Sensors are mounted in
line within a few degrees (the real sets here: under 3 degrees)."""


def turn_agreement(raw: np.ndarray, groups: np.ndarray) -> float | None:
    """How alike G and M turn within the roll groups: +1 always alike, -1 always opposite.

    Within a group the instrument turns about its laser, and G and M turn with it by the same
    angle. For each shot and the next one or two of its group (in file order), the turn of G
    (the cross product of the two G readings taken about the group's mean) and that of M are
    compared; the sum of their dot products over the sum of their lengths is returned. The raw
    frames of the two sensors must be roughly in line, as they are on every instrument (sensors
    on one board). Linear in the shots, however large a group. None without a group of two.
    """
    groups = np.asarray(groups)
    order = np.argsort(groups, kind="stable")
    order = order[groups[order] > 0]
    if len(order) < 2:
        return None
    gs = groups[order]
    _, inv, counts = np.unique(gs, return_inverse=True, return_counts=True)
    v = raw[order, :6]
    sums = np.zeros((len(counts), 6))
    for c in range(6):
        sums[:, c] = np.bincount(inv, weights=v[:, c], minlength=len(counts))
    centred = v - (sums / counts[:, None])[inv]
    num = den = 0.0
    for step in (1, 2):
        same = np.flatnonzero(gs[step:] == gs[:-step])
        if len(same) == 0:
            continue
        a, b = centred[same], centred[same + step]
        cg = cross(a[:, :3], b[:, :3])
        cm = cross(a[:, 3:], b[:, 3:])
        num += float(np.sum(cg * cm))
        den += float(np.sum(np.linalg.norm(cg, axis=1) * np.linalg.norm(cm, axis=1)))
    return num / den if den > 0 else None


def _angle_spread(g: np.ndarray, m: np.ndarray) -> float:
    c = np.sum(g * m, axis=1) / (np.linalg.norm(g, axis=1) * np.linalg.norm(m, axis=1))
    return float(np.std(np.degrees(np.arcsin(np.clip(c, -1, 1)))))


def angle_consistency(raw: np.ndarray) -> float | None:
    """How much steadier the raw G-M angle gets if the frames are unmirrored: the spread over the
    shots of the angle between raw G and raw M, over the least spread that a mirroring change of
    one sensor (one axis negated, or two swapped) gives. Below 1 the frames are as they should be.

    The angle between gravity and the field is the same for every shot. Raw readings are near
    the calibrated ones on every instrument (sensors in line, gains alike), so the raw angle
    already holds within some degrees; with one axis reversed it does not. This sees the reversed
    laser axis (``gx`` or ``mx``) that :func:`turn_agreement` cannot. None with under 4 shots.
    """
    if len(raw) < 4 or not np.all(np.isfinite(raw)):
        return None
    g, m = raw[:, :3], raw[:, 3:6]
    spread = _angle_spread(g, m)
    variants = []
    for i in range(3):
        gi = g.copy()
        gi[:, i] *= -1
        variants.append(_angle_spread(gi, m))
    for i, j in ((0, 1), (0, 2), (1, 2)):
        mi = m.copy()
        mi[:, [i, j]] = mi[:, [j, i]]
        variants.append(_angle_spread(g, mi))
    best = min(variants)
    return spread / best if best > 0 else None


def mirrored_raw(raw: np.ndarray, groups: np.ndarray) -> bool:
    """Whether the raw shots alone say the frames are mirrored (:func:`turn_agreement` below
    :data:`MIRROR_LIMIT` or :func:`angle_consistency` above :data:`ANGLE_LIMIT`)."""
    if not np.all(np.isfinite(raw)):
        return False
    agree = turn_agreement(raw, groups)
    if agree is not None and agree < MIRROR_LIMIT:
        return True
    steady = angle_consistency(raw[np.asarray(groups) > 0])
    return steady is not None and steady > ANGLE_LIMIT


def frame_rotation_deg(a_g: np.ndarray, a_m: np.ndarray) -> tuple[float, float]:
    """The angle (degrees) by which a fit turns the G frame against the M frame, and the sign of
    the determinant of that turn (-1: the frames are mirrored)."""
    t = np.linalg.solve(a_m, a_g)
    u, _, vt = np.linalg.svd(t)
    r = u @ vt
    det = float(np.sign(np.linalg.det(r)))
    if det < 0:
        r = r @ np.diag([1.0, 1.0, -1.0])
    c = (np.trace(r) - 1) / 2
    return math.degrees(math.acos(max(-1.0, min(1.0, c)))), det


def _axes_text(perm: Sequence[int], signs: Sequence[float]) -> str:
    return ",".join(("-" if s < 0 else "") + AXES[p] for p, s in zip(perm, signs, strict=True))


def _candidates() -> list[tuple[str, list[int], list[float]]]:
    out = []
    for i in range(6):
        signs = [1.0] * 6
        signs[i] = -1.0
        out.append((f"negate {AXES[i]}", list(range(6)), signs))
    for base in (0, 3):
        for i, j in ((0, 1), (0, 2), (1, 2)):
            perm = list(range(6))
            perm[base + i], perm[base + j] = base + j, base + i
            out.append((f"swap {AXES[base + i]} and {AXES[base + j]}", perm, [1.0] * 6))
    return out


def axis_fixes(shots: Shots, groups: np.ndarray) -> list[str]:
    """The single-axis changes (one axis negated, or two of one sensor swapped) that make the G
    and M frames agree, as ``--axes`` values, best first.

    A change agrees when G and M then turn alike in every group and a linear fit of the changed
    shots keeps the two frames in line (same handedness, turned less than 45 degrees).
    """
    from distoxcal import _core
    from distoxcal.coefficients import Coefficients

    raw = shots.raw_f64
    found: list[tuple[float, str]] = []
    for _, perm, signs in _candidates():
        r = raw[:, perm] * np.asarray(signs)
        s = turn_agreement(r, groups)
        if s is None or s <= MIRROR_LIMIT:
            continue
        try:
            d = _core.fit(np.ascontiguousarray(r), groups, shots.status, algorithm="linear",
                          bound=False)
        except Exception:
            continue
        c = Coefficients.from_vector(d.coefficients)
        if not np.all(np.isfinite(c.vector)):
            continue
        angle, det = frame_rotation_deg(c.aG, c.aM)
        if det > 0 and angle < 45.0:
            found.append((float(d.delta_deg or 0.0), _axes_text(perm, signs)))
    return [t for _, t in sorted(found)]
