"""``distoxcal calib coverage|validate|crossval|report``: judging a stored calibration."""

from __future__ import annotations

import argparse
from typing import Any

from distoxcal.cli.options import add_json, print_json
from distoxcal.cli.store_common import add_db, add_instrument, open_store
from distoxcal.errors import OptionError
from distoxcal.result import CalibrationResult
from distoxcal.shots import Shots
from distoxcal.store import Store


def register_verbs(verbs: Any) -> None:
    """Add the verbs to ``calib``'s parser."""
    cv = verbs.add_parser("coverage", help="angular coverage of a calibration's shots",
                          description="How much of the sphere of directions the shots cover: "
                                      "raw, calibrated (under the latest computed result), G, "
                                      "M and roll, in percent; a warning under 95%.")
    cv.add_argument("name", metavar="NAME")
    add_instrument(cv)
    cv.add_argument("--png", metavar="FILE", help="draw the two hemisphere discs into FILE")
    cv.add_argument("--calibrated", action=argparse.BooleanOptionalAction, default=False,
                    help="draw the calibrated coverage rather than the raw")
    add_json(cv)
    add_db(cv)
    cv.set_defaults(run=run_coverage)

    va = verbs.add_parser("validate", help="validate two calibrations against each other",
                          description="Each calibration's accuracy on the other's shots, and "
                                      "the difference of the directions the two give for the "
                                      "same shots, from their latest computed results.")
    va.add_argument("a", metavar="A")
    va.add_argument("b", metavar="B")
    add_instrument(va, "the instrument of A and B, where two have calibrations of those names")
    add_json(va)
    add_db(va)
    va.set_defaults(run=run_validate)

    cr = verbs.add_parser("crossval", help="in-sample and leave-one-group-out figures",
                          description="The spread of each group's calibrated directions under "
                                      "the fit of all shots, and with each group of two or "
                                      "more shots left out in turn and computed from the "
                                      "others, with the latest computed result's algorithm "
                                      "and settings.")
    cr.add_argument("name", metavar="NAME")
    add_instrument(cr)
    add_json(cr)
    add_db(cr)
    cr.set_defaults(run=run_crossval)

    rp = verbs.add_parser("report", help="write a report of the latest computed result",
                          description="An HTML or PDF report (by the suffix of FILE): "
                                      "instrument, date, settings, coefficients, in-sample and "
                                      "cross-validated errors, error histogram, coverage discs, "
                                      "the per-shot table and its flags.")
    rp.add_argument("name", metavar="NAME")
    add_instrument(rp)
    rp.add_argument("-o", "--output", required=True, metavar="FILE")
    add_json(rp)
    add_db(rp)
    rp.set_defaults(run=run_report)


def latest(st: Store, name: str, instrument: str | None) -> tuple[Any, Shots,
                                                                   CalibrationResult]:
    """A calibration, its shots and its latest computed result (of sensor set 1), checked to
    belong to the shots as they are now."""
    cal = st.calibration(name, instrument=instrument)
    table = st.shots(cal)
    stored = st.latest_result(cal, computed=True)
    if stored is None:
        raise OptionError("NAME", name, "a calibration with a computed result "
                          "(distoxcal calib compute NAME)")
    if stored.shot_seqs is not None and tuple(stored.shot_seqs) != tuple(table.seq.tolist()):
        raise OptionError("NAME", name, "a calibration whose shots are those of its latest "
                          "result: the shots changed since, compute it again")
    r = stored.results[0]
    # The result's groups are those it was computed with.
    return cal, table.shots.with_groups(r.groups), r


def run_coverage(args: argparse.Namespace) -> int:
    """Run ``calib coverage``."""
    from distoxcal.coverage import coverage
    from distoxcal.report.plots import save_coverage_png

    with open_store(args) as st:
        cal = st.calibration(args.name, instrument=args.instrument)
        stored = st.latest_result(cal, computed=True)
        table = st.shots(cal)
        shots, result = table.shots, None
        if stored is not None and stored.results:
            # the shots as the result was computed from them, in its groups
            shots, result = stored.computed_shots(table)[1], stored.results[0]
    c = coverage(shots, result)
    if args.png:
        save_coverage_png(c, args.png, calibrated=args.calibrated)
    if args.json:
        print_json({**c.to_dict(), "warning": c.warning, "png": args.png})
        return 0
    cal_txt = "-" if c.calibrated is None else f"{c.calibrated:.1f}%"
    print(f"{cal.name}: coverage raw {c.raw:.1f}%, calibrated {cal_txt}, G {c.g:.1f}%, "
          f"M {c.m:.1f}%, roll {c.roll:.1f}%")
    if c.warning:
        print(f"warning: {c.warning}")
    if args.png:
        print(args.png)
    return 0


def run_validate(args: argparse.Namespace) -> int:
    """Run ``calib validate``."""
    from distoxcal.validation import validate

    with open_store(args) as st:
        _, sa, ra = latest(st, args.a, args.instrument)
        _, sb, rb = latest(st, args.b, args.instrument)
    v = validate(sa, ra, sb, rb)
    if args.json:
        print_json(v.to_dict())
        return 0
    print(f"Validation of {args.a} against {args.b}")
    print(f"Accuracy of {args.b} on {args.a}'s shots: {v.b_on_a['mean_deg']:.3f} ± "
          f"{v.b_on_a['stddev_deg']:.3f}° (max {v.b_on_a['max_deg']:.3f}°)")
    print(f"Accuracy of {args.a} on {args.b}'s shots: {v.a_on_b['mean_deg']:.3f} ± "
          f"{v.a_on_b['stddev_deg']:.3f}° (max {v.a_on_b['max_deg']:.3f}°)")
    d = v.difference
    print(f"Direction difference: {d['mean_deg']:.3f} ± {d['stddev_deg']:.3f}° "
          f"(max {d['max_deg']:.3f}°)")
    from distoxcal.report.text import histogram_text

    for label, vals in (("A on B", v.a_on_b["values_deg"]), ("B on A", v.b_on_a["values_deg"]),
                        ("difference", d["values_deg"])):
        print(f"\n{label}:")
        print(histogram_text(vals))
    return 0


def run_crossval(args: argparse.Namespace) -> int:
    """Run ``calib crossval``."""
    import time

    from distoxcal.calibrate import cross_validate

    with open_store(args) as st:
        cal, shots, r = latest(st, args.name, args.instrument)
    t0 = time.perf_counter()
    cv = cross_validate(shots, **r.options())
    ms = (time.perf_counter() - t0) * 1e3
    if args.json:
        print_json({**cv, "milliseconds": ms})
        return 0
    i, c = cv["in_sample"], cv["crossval"]
    print(f"{cal.name} ({r.algorithm}): in-sample RMS {i['rms_deg']:.3f}° (mean "
          f"{i['mean_deg']:.3f}°, max {i['max_deg']:.3f}°); leave one group out RMS "
          f"{c['rms_deg']:.3f}° (mean {c['mean_deg']:.3f}°, max {c['max_deg']:.3f}°); "
          f"{ms:.1f} ms")
    return 0


def run_report(args: argparse.Namespace) -> int:
    """Run ``calib report``."""
    from distoxcal.report.calibration import report_data, write_report

    with open_store(args) as st:
        cal, shots, r = latest(st, args.name, args.instrument)
        inst = st.instrument(cal.instrument)
    info = {"calibration": cal.name, "instrument": f"{inst.name} ({inst.family_title}"
            + (f", firmware {inst.firmware}" if inst.firmware else "") + ")",
            "date": cal.date or "-"}
    if cal.comment:
        info["comment"] = cal.comment
    path = write_report(report_data(shots, r, title=cal.name, info=info), args.output)
    if args.json:
        print_json({"report": str(path)})
    else:
        print(path)
    return 0
