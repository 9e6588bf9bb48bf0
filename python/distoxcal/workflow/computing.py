"""Computing a stored calibration: its options resolved, every sensor set calibrated, the result
stored. The store stores and the API computes; this joins them, for the command line (``calib
compute``), the workbench (``POST /api/calibrations/{id}/compute``) and the guided session."""

from __future__ import annotations

from typing import Any

from distoxcal.calibrate import ALGORITHMS, calibrate_sets
from distoxcal.errors import OptionError
from distoxcal.grouping import POLICIES
from distoxcal.store import Calibration, Store, StoredResult, StoreInputError

__all__ = ["compute", "compute_options"]


def compute_options(st: Store, cal: Calibration, *, algorithm: str | None = None,
                    groups: str | None = None, eps: float | None = None,
                    max_iterations: int | None = None, **options: Any) -> dict[str, Any]:
    """The options of :func:`distoxcal.calibrate` a stored calibration is computed with.

    Those given win; the others come from the calibration's settings, then calibrate's
    defaults. ``auto`` (a calibration's default) gets the instrument's family and firmware, so
    that it chooses among the algorithms the instrument accepts; the instrument's axis maps
    apply unless the options give their own; a calibration's site (and date) weigh its dip.
    """
    if algorithm is not None and algorithm not in ALGORITHMS:
        raise OptionError("algorithm", algorithm, ALGORITHMS)
    if groups is not None and groups not in POLICIES:
        raise OptionError("groups", groups, POLICIES)
    settings = cal.settings
    opts: dict[str, Any] = {
        "algorithm": algorithm or cal.algorithm,
        "groups": groups or settings.get("groups"),
        "eps": eps if eps is not None else settings.get("eps", 1e-6),
        "max_iterations": max_iterations if max_iterations is not None
        else settings.get("max_iterations", 200),
    }
    if opts["algorithm"] == "auto" and "family" not in options:
        opts.update(st.calibrate_options(cal.instrument_id))
    inst = st.instrument(cal.instrument_id)
    maps = (("axes", inst.axes), ("axes2", inst.axes2 if cal.sensors == 2 else None))
    opts.pop("axes", None)
    opts.pop("axes2", None)
    opts.update({k: v for k, v in maps if v and k not in options})
    if cal.site and "site" not in options:
        from distoxcal.site import file_date

        opts.update(site=cal.site, date=file_date(cal.date))
    opts.update(options)
    return opts


def compute(st: Store, name: str | int | Calibration, *, instrument: str | int | None = None,
            sensor_set: int | None = None, **options: Any) -> StoredResult:
    """Compute a calibration of the store from its stored shots, and store the result (with
    each shot's error in it).

    Options as :func:`distoxcal.calibrate`, resolved by :func:`compute_options`. A calibration
    with two sensor sets computes both (a 104-byte block) unless ``sensor_set`` picks one:
    :func:`distoxcal.calibrate.calibrate_sets`.

    Examples
    --------
    >>> import distoxcal
    >>> st = Store(":memory:")
    >>> _ = st.add_instrument("X310-1", family="X310")
    >>> _ = st.import_shots(distoxcal.load("tests/data/real/distox2-a.csv"), name="jan",
    ...                     instrument="X310-1")
    >>> stored = compute(st, "jan", algorithm="linear", groups="four")
    >>> stored.figures["iterations"], len(stored.block), st.latest_result("jan").id == stored.id
    (37, 52, True)
    >>> st.close()

    """
    if sensor_set is not None and sensor_set not in (1, 2):
        raise OptionError("sensor_set", sensor_set, "1 or 2")
    with st.atomic():
        cal = st.calibration(name, instrument=instrument)
        if sensor_set == 2 and cal.sensors != 2:
            raise OptionError("sensor_set", sensor_set, "1: this calibration has one set")
        table = st.shots(cal)
        if len(table) == 0:
            raise StoreInputError(f"calibration {cal.name!r} has no shots")
        opts = compute_options(st, cal, **options)
        computed = calibrate_sets(table.shots, sensor_set=sensor_set or (
            None if cal.sensors == 2 else 1), **opts)
        return st.add_computed(cal, computed, table.seq.tolist())
