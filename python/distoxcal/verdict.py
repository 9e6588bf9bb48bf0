"""Whether a calibration may be trusted: a verdict (good, doubtful, bad) with its reasons.

A calibration can be consistent with its own shots and still be wrong: mirrored sensor axes, a
design of shots that does not pin the coefficients down, a model that collapsed onto a trivial
answer. :func:`judge` looks at the shots, their design and the fitted result and says what is
wrong and what to do, in a caver's words. Each limit below says why it is where it is; the real
calibration sets in ``tests/data`` stay clear of every one (``tests/verdict``).

>>> import distoxcal
>>> r = distoxcal.calibrate("tests/data/real/distox2-a.csv", algorithm="linear")
>>> r.verdict.level, [x.code for x in r.verdict.reasons]
('good', [])
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from distoxcal.fields import gm_angle
from distoxcal.simulate import AXES, STANDARD_DESIGN, _rot

if TYPE_CHECKING:
    from distoxcal.coefficients import Coefficients
    from distoxcal.result import CalibrationResult
    from distoxcal.shots import Shots

__all__ = [
    "ANGLE_LIMIT",
    "BAD_ROTATION_DEG",
    "DESIGN_BAD",
    "DESIGN_DOUBTFUL",
    "DIP_LIMIT_DEG",
    "DIP_MISMATCH_DEG",
    "FIELD_ANGLE_DEG",
    "FIELD_SHOTS",
    "FIELD_STRENGTH",
    "LEVELS",
    "MIN_GROUPS",
    "MIRROR_LIMIT",
    "SINGULAR_CONDITION",
    "DesignBound",
    "Reason",
    "Verdict",
    "angle_consistency",
    "axis_fixes",
    "design_bound",
    "fit_reasons",
    "frame_rotation_deg",
    "judge",
    "turn_agreement",
]

LEVELS = ("good", "doubtful", "bad")
"""Verdict levels, from best to worst."""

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

DESIGN_DOUBTFUL = 2.0
"""The design's predicted direction error (Cramér-Rao bound at equal noise) over that of the
standard 14 directions x 4 rolls, above which the shots do not pin the calibration down well: at
twice the standard's error a calibration needs four times the shots for the same accuracy. The
real sets of 48 and 56 shots here are at 0.99 to 1.22."""

DESIGN_BAD = 10.0
"""The same ratio above which the design is bad: ten times the standard's error is about 1 degree
at the noise of a good DistoX, the error the whole calibration is meant to stay under."""

SINGULAR_CONDITION = 1e3
"""Condition number of a fitted G or M matrix above which it is near singular: a real sensor's
three axes are alike within tens of percent (the real sets here: under 1.2)."""

DIP_LIMIT_DEG = 88.0
"""A calibrated dip beyond this is a collapsed fit: the magnetic field is nowhere on Earth
steeper than about 87 degrees outside the magnetic poles, where nobody calibrates."""

DIP_MISMATCH_DEG = 5.0
"""Calibrated dip against the geomagnetic model's, beyond which the site or the calibration is
off: the model is good to well under a degree away from local anomalies, and a good calibration's
dip to about one."""

FIELD_STRENGTH = 0.05
"""Relative deviation of a shot's calibrated |M| from the median beyond which it is anomalous:
a good calibration holds |M| within 1-2% (real sets here: under 3%); iron nearby changes it by
more."""

FIELD_ANGLE_DEG = 3.0
"""Deviation of a shot's calibrated G-M angle from the median beyond which it is anomalous:
good calibrations hold it within about 1 degree (real sets here: under 2)."""

FIELD_SHOTS = 3
"""Anomalous shots needed for ``field-anomaly``: one or two wild shots are outliers (ml names and
down-weights them); iron near the site disturbs several."""

MIN_GROUPS = 8
"""Roll groups (two or more shots) below which the calibration rests on too few directions: with
fewer, one bad group tips the fit and leaving one group out says little. The standard design
has 14."""

_RANK = {lv: i for i, lv in enumerate(LEVELS)}


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product (numpy's is slow on small arrays)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


@dataclass(frozen=True)
class Reason:
    """One thing wrong with a calibration: a code, its level, what to tell the caver, the measured
    value and the limit it crossed (None where there is no number)."""

    code: str
    level: str
    text: str
    value: float | None = None
    limit: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"code": self.code, "level": self.level, "text": self.text,
                "value": _num(self.value), "limit": _num(self.limit)}


def _median(x: np.ndarray) -> float:
    """The median, NaN if any value is (``np.median`` would import ``numpy.ma``: some 40 ms of
    every command's start)."""
    v = np.sort(np.asarray(x, dtype=np.float64).ravel())
    if not len(v) or np.isnan(v[-1]):
        return math.nan
    k = len(v) // 2
    return float(v[k] if len(v) % 2 else (v[k - 1] + v[k]) / 2)


def _num(x: float | None) -> float | None:
    if x is None:
        return None
    f = float(x)
    return f if math.isfinite(f) else None


@dataclass(frozen=True)
class Verdict:
    """Whether a calibration may be trusted: ``level`` (good, doubtful or bad) and the reasons.

    ``design_ratio`` is the Cramér-Rao bound of the shots' design over that of the standard
    14 x 4 design at the same noise (:func:`design_bound`): every result carries it, whatever its
    algorithm. None where it was not computed.
    """

    level: str
    reasons: tuple[Reason, ...] = ()
    design_ratio: float | None = None
    design: DesignBound | None = field(default=None, compare=False, repr=False)
    """The design bound the ratio came from (not serialised): the guided session's running
    fit reads its bound here instead of computing it again."""

    @property
    def codes(self) -> tuple[str, ...]:
        """The reasons' codes."""
        return tuple(r.code for r in self.reasons)

    def to_dict(self) -> dict[str, Any]:
        """``{"level", "reasons": [{"code", "level", "text", "value", "limit"}],
        "design_ratio"}``."""
        return {"level": self.level, "reasons": [r.to_dict() for r in self.reasons],
                "design_ratio": _num(self.design_ratio)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Verdict:
        """Read :meth:`to_dict`'s form."""
        return cls(level=str(d["level"]), reasons=tuple(
            Reason(code=str(r["code"]), level=str(r.get("level", d["level"])),
                   text=str(r["text"]), value=r.get("value"), limit=r.get("limit"))
            for r in d.get("reasons", ())), design_ratio=d.get("design_ratio"))

    @classmethod
    def of(cls, reasons: Sequence[Reason], design_ratio: float | None = None,
           design: DesignBound | None = None) -> Verdict:
        """The verdict of these reasons: the worst of their levels, worst reasons first."""
        rs = tuple(sorted(reasons, key=lambda r: -_RANK[r.level]))
        return cls(level=rs[0].level if rs else "good", reasons=rs,
                   design_ratio=_num(design_ratio), design=design)

    def text(self) -> str:
        """The verdict as lines for a terminal."""
        head = {"good": "Verdict: good", "doubtful": "Verdict: DOUBTFUL",
                "bad": "Verdict: BAD - do not write this calibration to the instrument"}
        lines = [head[self.level]]
        if self.design_ratio is not None:
            lines.append(f"  the shots' design leaves {self.design_ratio:.2f} x the uncertainty "
                         "of the standard 14 directions x 4 rolls")
        for r in self.reasons:
            lines += textwrap.wrap(f"{r.code} ({r.level}): {r.text}", width=98,
                                   initial_indent="  ", subsequent_indent="    ",
                                   break_on_hyphens=False, break_long_words=False)
        return "\n".join(lines)


# -- mirrored axes from the raw shots ------------------------------------------------------------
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
        cg = _cross(a[:, :3], b[:, :3])
        cm = _cross(a[:, 3:], b[:, 3:])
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


# -- the design ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class DesignBound:
    """The Cramér-Rao bound of a design of shots: the RMS direction error over the sphere that
    any unbiased calibration of these shots has at least, for a unit of noise, and its ratio to
    that of the standard 14 x 4 design at the same noise and dip (inf: some coefficient is not
    determined at all). ``worst`` is the bound of the worst of the sphere's orientations, for
    the same unit of noise (the guided session's stop rule, :mod:`distoxcal.guidance`)."""

    rms: float
    standard: float
    ratio: float
    worst: float = math.nan
    dof: float = math.nan
    """Effective degrees of freedom of the RMS error's spread from calibration to calibration:
    the RMS error of one calibration is ``rms`` on average, and within :meth:`rms_upper`."""

    def rms_upper(self, q: float = 0.95) -> float:
        """The RMS direction error over the sphere that a calibration of this design stays
        within with probability ``q`` (per unit of noise): ``rms`` on average, more for one."""
        if not math.isfinite(self.rms) or not self.dof > 0:
            return math.inf
        return self.rms * math.sqrt(chi2_quantile(q, self.dof) / self.dof)

    def to_dict(self) -> dict[str, float | None]:
        """A JSON-ready dict."""
        return {"rms": _num(self.rms), "standard": _num(self.standard),
                "ratio": _num(self.ratio), "worst": _num(self.worst), "dof": _num(self.dof)}


def _orientations(gm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Azimuth, clino, roll (radians) of each shot and the dip, from G and M in the device frame."""
    g = gm[:, :3] / np.linalg.norm(gm[:, :3], axis=1, keepdims=True)
    m = gm[:, 3:] / np.linalg.norm(gm[:, 3:], axis=1, keepdims=True)
    w = _cross(m, g)
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    n = _cross(g, w)
    az = np.arctan2(-w[:, 0], n[:, 0])
    cl = -np.arctan2(g[:, 0], np.hypot(n[:, 0], w[:, 0]))
    roll = np.arctan2(g[:, 1], g[:, 2])
    dip = float(np.arcsin(np.clip(_median(np.sum(g * m, axis=1)), -1, 1)))
    return az, cl, roll, dip


def _laser(g: np.ndarray, m: np.ndarray) -> np.ndarray:
    """The laser's direction in the world (north, west, down) from G and M in the device frame."""
    g = g / np.linalg.norm(g, axis=-1, keepdims=True)
    w = _cross(m, g)
    w /= np.linalg.norm(w, axis=-1, keepdims=True)
    n = _cross(g, w)
    return np.stack([n[..., 0], w[..., 0], g[..., 0]], axis=-1)


def _bound(az: np.ndarray, cl: np.ndarray, roll: np.ndarray, member: np.ndarray,
           dip: float) -> float:
    """RMS direction error bound (radians per unit noise) of shots with these orientations."""
    return _bounds(az, cl, roll, member, dip)[0]


def _bounds(az: np.ndarray, cl: np.ndarray, roll: np.ndarray, member: np.ndarray,
            dip: float) -> tuple[float, float, float]:
    """RMS and worst direction error bound over the sphere (radians per unit noise) of shots
    with these orientations, and the effective degrees of freedom of the RMS error's spread.

    The linear model: raw G = C_G g + c_G and raw M = C_M m + c_M with unit g and m, noise of one
    unit on every reading; unknowns the 24 coefficients and the dip, each group's azimuth and
    clino and each shot's roll (the first shot's roll held: the turn about the laser is free).
    """
    n = len(az)
    ng = int(member.max()) + 1
    h = 1e-6
    g, m = _rot(az, cl, roll, dip)

    def d(which: str) -> tuple[np.ndarray, np.ndarray]:
        args = {"az": az, "cl": cl, "roll": roll}
        args[which] = args[which] + h
        gp, mp = _rot(args["az"], args["cl"], args["roll"], dip)
        return (gp - g) / h, (mp - m) / h

    _, dm_az = d("az")
    dg_cl, dm_cl = d("cl")
    dg_roll, dm_roll = d("roll")
    _, m_dip = _rot(az, cl, roll, dip + h)
    dm_dip = (m_dip - m) / h
    # Each shot's Jacobian is nonzero in 25 columns of the calibration and dip, 2 of its group
    # (azimuth, clino) and 1 of its own roll: the information is built from these blocks, the
    # roll and then the group unknowns eliminated in closed form (a Schur complement each).
    a = np.zeros((n, 6, 25))
    for k in range(3):
        a[:, k, 3 * k:3 * k + 3] = g            # C_G row k
        a[:, k, 9 + k] = 1.0                    # c_G
        a[:, 3 + k, 12 + 3 * k:15 + 3 * k] = m  # C_M row k
        a[:, 3 + k, 21 + k] = 1.0               # c_M
    a[:, 3:, 24] = dm_dip
    q = np.zeros((n, 6, 2))
    q[:, 3:, 0] = dm_az
    q[:, :3, 1] = dg_cl
    q[:, 3:, 1] = dm_cl
    r = np.concatenate([dg_roll, dm_roll], axis=1)  # (n, 6)
    rr = np.sum(r * r, axis=1)
    rr[0] = np.inf  # the roll gauge: the first shot's roll is held
    ra = np.einsum("ni,nij->nj", r, a) / np.sqrt(rr)[:, None]
    rq = np.einsum("ni,nij->nj", r, q) / np.sqrt(rr)[:, None]
    ra[0], rq[0] = 0.0, 0.0
    flat = a.reshape(-1, 25)
    aa = flat.T @ flat - ra.T @ ra
    aq = np.matmul(a.transpose(0, 2, 1), q) - ra[:, :, None] * rq[:, None, :]
    qq = np.einsum("nia,nib->nab", q, q) - rq[:, :, None] * rq[:, None, :]
    aq_k = np.zeros((ng, 25, 2))
    qq_k = np.zeros((ng, 2, 2))
    np.add.at(aq_k, member, aq)
    np.add.at(qq_k, member, qq)
    try:
        w = np.matmul(aq_k, np.linalg.pinv(qq_k))
        s = aa - np.matmul(w, aq_k.transpose(0, 2, 1)).sum(axis=0)
        cov = np.linalg.inv(s[:24, :24] - np.outer(s[:24, 24], s[24, :24]) / s[24, 24])
    except np.linalg.LinAlgError:
        return math.inf, math.inf, math.nan
    if not np.all(np.isfinite(cov)) or np.linalg.cond(s) > 1e12:
        return math.inf, math.inf, math.nan
    jd = _propagation(round(math.degrees(dip), 6))
    var = np.maximum(np.einsum("nij,jk,nik->n", jd, cov, jd), 0.0)
    # The RMS error squared over the sphere is a quadratic form of the coefficients' error,
    # d' A d with A the sphere's mean of jd' jd: a weighted sum of chi-squares whose spread
    # its effective degrees of freedom give (Satterthwaite: tr(M)^2 / tr(M^2), M = cov A).
    m = cov @ _sphere_metric(round(math.degrees(dip), 6))
    tr2 = float(np.trace(m @ m))
    dof = float(np.trace(m)) ** 2 / tr2 if tr2 > 0 else math.nan
    return (float(math.sqrt(float(np.mean(var)))), float(math.sqrt(float(np.max(var)))), dof)


@lru_cache(maxsize=64)
def _sphere_metric(dip_deg: float) -> np.ndarray:
    """The sphere's mean of jd' jd (24 x 24): the RMS direction error squared of a coefficient
    error d is d' A d."""
    jd = _propagation(dip_deg)
    a: np.ndarray = np.einsum("nij,nik->jk", jd, jd) / len(jd)
    a.setflags(write=False)
    return a


def chi2_quantile(q: float, dof: float) -> float:
    """The ``q`` quantile of a chi-square of ``dof`` degrees of freedom (Wilson and Hilferty's
    cube-root normal approximation, within 1% from 3 degrees of freedom on)."""
    from statistics import NormalDist

    z = NormalDist().inv_cdf(q)
    c = 2.0 / (9.0 * dof)
    return dof * max(1.0 - c + z * math.sqrt(c), 0.0) ** 3


@lru_cache(maxsize=64)
def _propagation(dip_deg: float) -> np.ndarray:
    """How the 24 coefficients move the calibrated laser direction of 128 orientations spread
    over the sphere, at the nominal calibration (identity, no offsets): shape (128, 3, 24)."""
    dip = math.radians(dip_deg)
    h = 1e-6
    k = np.arange(128)
    taz = (k * math.pi * (3 - math.sqrt(5))) % (2 * math.pi)
    tcl = np.arcsin(1 - (2 * k + 1) / 128)
    troll = (k * (math.sqrt(2) - 1)) % 1.0 * 2 * math.pi
    tg, tm = _rot(taz, tcl, troll, dip)
    base = _laser(tg, tm)
    jd = np.zeros((128, 3, 24))
    for q in range(24):
        # Perturbing a coefficient by h moves the calibrated reading by -h times its effect.
        gq, mq = tg.copy(), tm.copy()
        if q < 9:
            gq[:, q // 3] -= h * tg[:, q % 3]
        elif q < 12:
            gq[:, q - 9] -= h
        elif q < 21:
            mq[:, (q - 12) // 3] -= h * tm[:, (q - 12) % 3]
        else:
            mq[:, q - 21] -= h
        jd[:, :, q] = (_laser(gq, mq) - base) / h
    jd.setflags(write=False)
    return jd


@lru_cache(maxsize=64)
def _standard(dip_deg: float) -> float:
    design = np.repeat(np.radians(np.array(STANDARD_DESIGN)), 4, axis=0)
    roll = np.radians(np.tile([0.0, 90.0, 180.0, 270.0], len(STANDARD_DESIGN)) + 10.0)
    member = np.repeat(np.arange(len(STANDARD_DESIGN)), 4)
    return _bound(design[:, 0], design[:, 1], roll, member, math.radians(dip_deg))


def design_bound(shots: Shots, groups: np.ndarray,
                 result: CalibrationResult | None = None) -> DesignBound:
    """The Cramér-Rao bound of the design of these shots, against the standard design's.

    It depends on the shots' orientations and the noise, not on the algorithm, so every result
    can carry it. The orientations come from the result's calibrated readings when its
    coefficients are sane, else from the raw readings (raw axes are the device's within a few
    degrees, which is plenty for a design). Shots outside the fit (deleted, group <= 0) do not
    count.
    """
    use = (np.asarray(groups) > 0) & (np.asarray(shots.status) == 0)
    raw = shots.raw_f64[use]
    gm = raw / 24000.0
    if result is not None and _sane(result.coefficients.aG, result.coefficients.aM):
        gm = result.apply(raw)
    if len(gm) < 4 or not np.all(np.isfinite(gm)):
        return DesignBound(math.inf, math.nan, math.inf, math.inf)
    az, cl, roll, dip = _orientations(gm)
    _, member = np.unique(np.asarray(groups)[use], return_inverse=True)
    dip_deg = round(math.degrees(dip))
    try:
        rms, worst, dof = _bounds(az, cl, roll, member, math.radians(dip_deg))
    except (np.linalg.LinAlgError, FloatingPointError, ValueError):
        rms = worst = math.inf
        dof = math.nan
    std = _standard(float(dip_deg))
    return DesignBound(rms, std, rms / std if math.isfinite(rms) else math.inf, worst, dof)


def _sane(a_g: np.ndarray, a_m: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(a_g)) and np.all(np.isfinite(a_m))
                and np.linalg.cond(a_g) < SINGULAR_CONDITION
                and np.linalg.cond(a_m) < SINGULAR_CONDITION)


# -- the fit -------------------------------------------------------------------------------------
def fit_reasons(coefficients: Mapping[str, Any] | Coefficients, dip_deg: float, converged: bool,
                iterations: int | None = None) -> list[Reason]:
    """The reasons that come from a fit alone (its coefficients, dip and convergence).

    ``coefficients`` gives ``aG bG aM bM nL`` by name, as a result's coefficients or a dict do.
    ``auto`` uses these to pass over a candidate that is bad.
    """
    out: list[Reason] = []
    arrays = {k: np.asarray(coefficients[k], dtype=np.float64) for k in
              ("aG", "bG", "aM", "bM", "nL")}
    if not all(np.all(np.isfinite(a)) for a in arrays.values()) or not math.isfinite(dip_deg):
        bad = [k for k, a in arrays.items() if not np.all(np.isfinite(a))] or ["dip"]
        return [Reason("non-finite", "bad",
                       f"The fit produced a coefficient that is not a number ({', '.join(bad)}): "
                       "the shots cannot be calibrated as they are. Check them for damaged "
                       "readings and take the calibration again.")]
    a_g, a_m = arrays["aG"], arrays["aM"]
    cond = max(float(np.linalg.cond(a_g)), float(np.linalg.cond(a_m)))
    if cond > SINGULAR_CONDITION:
        out.append(Reason("degenerate-fit", "bad",
                          "A fitted sensor matrix is near singular: the fit collapsed onto a "
                          "trivial answer, and its small error means nothing. The readings do "
                          "not look like a calibration; check the file and take the shots again.",
                          cond, SINGULAR_CONDITION))
    if abs(dip_deg) > DIP_LIMIT_DEG:
        out.append(Reason("degenerate-fit", "bad",
                          f"The calibrated dip is {dip_deg:.1f}°: the fit made the magnetic field "
                          "point straight down or up, which no calibration site has. The "
                          "calibration is worthless whatever its error; take the shots again.",
                          dip_deg, DIP_LIMIT_DEG))
    if cond <= SINGULAR_CONDITION:
        angle, det = frame_rotation_deg(a_g, a_m)
        if det < 0:
            out.append(Reason("mirrored-axes", "bad",
                              "The fitted G and M frames are mirror images of each other (their "
                              "matrices' determinants differ in sign): one raw axis of one sensor "
                              "is reversed or two are swapped.", -1.0, 0.0))
        elif angle > BAD_ROTATION_DEG:
            out.append(Reason("mirrored-axes", "bad",
                              f"The fit turned the G frame {angle:.0f}° against the M frame, so "
                              "that gravity came out upside down and the dip changed sign: one "
                              "raw axis of one sensor is reversed.", angle, BAD_ROTATION_DEG))
    if not converged:
        it = f" after {iterations} iterations" if iterations is not None else ""
        out.append(Reason("not-converged", "doubtful",
                          f"The fit did not converge{it}: the coefficients may be far from the "
                          "best. Look for bad shots or groups, or take the calibration again."))
    return out


def _field_reason(shots: Shots, result: CalibrationResult) -> Reason | None:
    use = (np.asarray(result.groups) > 0) & (np.asarray(shots.status) == 0)
    if not _sane(result.coefficients.aG, result.coefficients.aM) or use.sum() < 8:
        return None
    gm = result.apply(shots.raw_f64[use])
    mag = np.linalg.norm(gm[:, 3:], axis=1)
    ang = gm_angle(gm)
    dev_m = np.abs(mag / _median(mag) - 1)
    dev_a = np.abs(ang - _median(ang))
    off = (dev_m > FIELD_STRENGTH) | (dev_a > FIELD_ANGLE_DEG)
    count = int(off.sum())
    if count == 0:
        return None
    index = np.flatnonzero(use)[off]
    numbers = (index + 1).tolist()
    shown = ", ".join(map(str, numbers[:8])) + (" ..." if len(numbers) > 8 else "")
    if count < FIELD_SHOTS:
        if set(index.tolist()) <= set(() if result.ml is None else result.ml.outliers):
            return None  # the fit has named and down-weighted them already
        return Reason("outlier-shots", "doubtful",
                      f"Shot{'s' if count > 1 else ''} {shown} see{'' if count > 1 else 's'} a "
                      f"magnetic field whose strength or angle to gravity is far off the rest "
                      f"(over {FIELD_STRENGTH:.0%} or {FIELD_ANGLE_DEG:.0f}°), and the fit took "
                      "them at full weight. Delete them, or compute with --algorithm ml, which "
                      "names and down-weights such shots.", float(count), 1.0)
    return Reason("field-anomaly", "doubtful",
                  f"{count} shots ({shown}) see a magnetic field whose strength or angle to "
                  f"gravity is far off the rest (over {FIELD_STRENGTH:.0%} or "
                  f"{FIELD_ANGLE_DEG:.0f}°): iron or a current near the calibration site. "
                  "Move away from metal (car, rails, reinforced concrete, headlamp batteries) "
                  "and take those shots again.", float(count), float(FIELD_SHOTS))


def judge(shots: Shots, result: CalibrationResult, *, expected_dip: float | None = None,
          fixes: bool = True) -> Verdict:
    """The verdict on a calibration result of these shots.

    Parameters
    ----------
    shots : Shots
        The shots the result was computed from (sensor set 1, or the result's sensor set).
    result : CalibrationResult
        The result.
    expected_dip : float, optional
        The site's dip from a geomagnetic model, degrees: adds ``dip-mismatch``.
    fixes : bool
        Name the ``--axes`` changes that would unmirror mirrored frames (a dozen quick linear
        fits; only run when the frames are mirrored).

    """
    if result.sensor_set == 2 and shots.raw2 is not None:
        shots = shots.replace(raw=shots.raw2, raw2=None)
    groups = np.asarray(result.groups)
    reasons = fit_reasons(result.coefficients, float(result.figures.dip_deg),
                          bool(result.converged), int(result.iterations))
    fatal = any(r.code in ("non-finite", "degenerate-fit") for r in reasons)
    mirrored = [r for r in reasons if r.code == "mirrored-axes"]
    # The design is judged from the raw orientations (raw axes are the device's within some
    # degrees: plenty for a design) and, where the fit converged and is sound, from the
    # calibrated ones too; the worse of the two counts, so that a fit that wandered cannot make a
    # design look better (nor one that stopped half-way worse).
    design = design_bound(shots, groups, None)
    if not (fatal or mirrored) and result.converged:
        calibrated = design_bound(shots, groups, result)
        if not calibrated.ratio <= design.ratio:
            design = calibrated
    if mirrored and design.ratio > DESIGN_BAD:
        # A fit of shots that do not pin it down wanders anywhere, mirrored frames included:
        # that is the design's fault, which ``underdetermined`` says; the raw test below stands.
        reasons = [r for r in reasons if r.code != "mirrored-axes"]
        mirrored = []
    use = (groups > 0) & (np.asarray(shots.status) == 0)
    # The raw tests need no fit: they run even where the fit collapsed (a collapse is often what
    # mirrored frames leave), not where the readings themselves are not numbers.
    finite = bool(np.all(np.isfinite(shots.raw_f64)))
    agree = turn_agreement(shots.raw_f64, np.where(use, groups, 0)) if finite else None
    steady = angle_consistency(shots.raw_f64[use]) if finite else None
    raw_reason = None
    if agree is not None and agree < MIRROR_LIMIT:
        raw_reason = Reason("mirrored-axes", "bad",
                            f"Within each group G and M turn in opposite senses (agreement "
                            f"{agree:+.2f}; a sound instrument gives +1): the raw G and M frames "
                            "are mirror images, one raw axis of one sensor is reversed or two "
                            "are swapped.", agree, MIRROR_LIMIT)
    elif steady is not None and steady > ANGLE_LIMIT:
        raw_reason = Reason("mirrored-axes", "bad",
                            "The angle between raw G and raw M wanders from shot to shot, and "
                            f"holds {steady:.1f} times steadier with one axis of one sensor "
                            "reversed or two swapped: the raw G and M frames are mirror images.",
                            steady, ANGLE_LIMIT)
    if raw_reason is not None:
        reasons = [r for r in reasons if r.code != "mirrored-axes"]
        mirrored = [raw_reason]
        reasons.append(raw_reason)
    if mirrored:
        advice = (" Directions can then be tens of degrees wrong even where the error looks "
                  "small, and calibration shots cannot tell which sensor is reversed, so "
                  "azimuths may run backwards. Do not write this calibration.")
        names = axis_fixes(shots, np.where(use, groups, 0)) if fixes else []
        option = "--axes2" if result.sensor_set == 2 else "--axes"
        if names:
            advice += (" Compute it again with " + " or ".join(f"{option} {n}" for n in names[:2])
                       + " and check the results against a few surveyed directions (distoxcal "
                       "check-targets) to tell which is right.")
        else:
            advice += f" Check the instrument's axis map ({option}) and its wiring."
        reasons = [Reason(r.code, r.level, r.text + advice, r.value, r.limit)
                   if r.code == "mirrored-axes" else r for r in reasons]
    if design.ratio > DESIGN_DOUBTFUL:
        from distoxcal import _core

        try:
            cov, _ = _core.coverage(shots.raw_f64, groups, shots.status, "raw")
            cov_txt = f", with {cov:.0f}% of the directions covered"
        except Exception:  # coverage is a comment here, never a failure
            cov_txt = ""
        level = "bad" if design.ratio > DESIGN_BAD else "doubtful"
        how = ("cannot determine some coefficients at all" if not math.isfinite(design.ratio)
               else f"leave directions {design.ratio:.1f} times as uncertain as the standard "
               "14 directions x 4 rolls at the same noise")
        reasons.append(Reason(
            "underdetermined", level,
            f"The shots {how}{cov_txt}: whatever the error says, the calibration is poorly "
            "pinned down. Take the standard set: 14 directions (4 level, 4 up and 4 down at "
            "45°, straight up and straight down), each at 4 rolls a quarter turn apart.",
            design.ratio, DESIGN_BAD if level == "bad" else DESIGN_DOUBTFUL))
    counted = groups[(groups > 0) & (np.asarray(shots.status) == 0)]
    _, sizes = np.unique(counted, return_counts=True)
    n_groups = int(np.sum(sizes >= 2))
    if n_groups < MIN_GROUPS:
        reasons.append(Reason(
            "few-groups", "doubtful",
            f"Only {n_groups} groups of two or more shots: one bad group can tip the fit and "
            f"checking each group against the others says little. Take at least {MIN_GROUPS} "
            "directions, each at several rolls (the standard set has 14).",
            float(n_groups), float(MIN_GROUPS)))
    sat = np.asarray(result.saturated)
    if sat.any():
        idx = (np.flatnonzero(sat) + 1).tolist()
        reasons.append(Reason(
            "saturated", "doubtful",
            f"Shots {', '.join(map(str, idx[:8]))} have a reading at the sensor's limit: their "
            "value is clipped and wrong. Delete them or take them again away from magnetic "
            "disturbances.", float(len(idx)), 0.0))
    if not fatal and not mirrored:
        field_reason = _field_reason(shots, result)
        if field_reason is not None:
            reasons.append(field_reason)
    if expected_dip is not None and not fatal and math.isfinite(result.figures.dip_deg):
        diff = abs(float(result.figures.dip_deg) - float(expected_dip))
        if diff > DIP_MISMATCH_DEG:
            reasons.append(Reason(
                "dip-mismatch", "doubtful",
                f"The calibrated dip {result.figures.dip_deg:.1f}° is {diff:.1f}° from the site's "
                f"{expected_dip:.1f}°: the calibration or the site is off. Check the site and "
                "the date, then look for iron near where the shots were taken.",
                diff, DIP_MISMATCH_DEG))
    return Verdict.of(reasons, design.ratio, design)
