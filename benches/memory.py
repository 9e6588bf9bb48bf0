"""Peak memory of reading any input of at most 20 MB (issue 21): under 200 MB.

Each input is read in a fresh process (``distoxcal.load``, or ``Store.import_topodroid`` for a
TopoDroid database) and its peak resident set is taken from the kernel (``ru_maxrss``), the
interpreter with numpy and distoxcal included (``VmHWM``: the high-water mark of the
process's own memory, which an exec starts afresh). The inputs: every format's writer filled to just
under 20 MB with random shots; SAP6's JSON and SAP5's .npz likewise; a 20 MB TopoDroid database
of one calibration (``r3-topodroid-many-rows.py``'s rows); and the hostile files of
``r3-npz-hostile.py`` (the zip bomb at its full 2.4 GB) and files over the limit, which must be
refused without being read. Run: ``python benches/memory.py``; the figures go into BENCHMARKS.md.
"""

from __future__ import annotations

import io
import json
import resource
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from distoxcal.io import FORMATS, MAX_FILE
from distoxcal.shots import Shots

ROOT = Path(__file__).resolve().parent.parent
LIMIT_MB = 200
CHILD = """
import sys, time
t = time.perf_counter()
kind, path = sys.argv[1], sys.argv[2]
try:
    if kind == "db":
        from distoxcal.store import Store
        with Store(sys.argv[3]) as st:
            st.import_topodroid(path)
        what = "imported"
    else:
        import distoxcal
        what = f"{len(distoxcal.load(path))} shots"
except Exception as e:
    what = f"refused: {type(e).__name__}: {str(e)[:70]}"
hwm = next(int(ln.split()[1]) for ln in open("/proc/self/status") if ln.startswith("VmHWM"))
print(hwm, time.perf_counter() - t, what)
"""


def shots(n: int, seed: int = 1) -> Shots:
    """``n`` random shots in groups of four."""
    rng = np.random.default_rng(seed)
    raw = rng.integers(-20000, 20000, size=(n, 6))
    return Shots.from_arrays(raw, groups=np.arange(n) // 4 + 1)


def filled(fmt: str, d: Path) -> Path:
    """A file of ``fmt`` just under MAX_FILE bytes."""
    one = len(FORMATS[fmt].write(shots(1000)).encode())  # type: ignore[misc]
    n = int(1000 * MAX_FILE / one * 0.97)
    text = FORMATS[fmt].write(shots(n))  # type: ignore[misc]
    while len(text.encode()) > MAX_FILE:
        n = int(n * 0.97)
        text = FORMATS[fmt].write(shots(n))  # type: ignore[misc]
    p = d / f"big-{fmt}{FORMATS[fmt].suffixes[0]}"
    p.write_text(text)
    return p


def npz(d: Path) -> Path:
    """An .npz of stored float64 arrays just under MAX_FILE bytes."""
    n = MAX_FILE // (2 * 3 * 8) - 1000
    rng = np.random.default_rng(2)
    p = d / "big.npz"
    m, g = rng.normal(size=(3, n)), rng.normal(size=(3, n))
    np.savez(p, m=50 * m / np.linalg.norm(m, axis=0), g=g / np.linalg.norm(g, axis=0))
    return p


def bomb(d: Path) -> Path:
    """r3-npz-hostile.py's zip bomb: 2.3 MB inflating to 2.4 GB."""
    p = d / "bomb.npz"
    n = 3 * 10**8
    d_ = "{'descr': '<f8', 'fortran_order': False, 'shape': (%d,), }" % n  # noqa: UP031
    h = d_ + " " * (64 - (len(d_) + 11) % 64) + "\n"
    head = b"\x93NUMPY\x01\x00" + len(h).to_bytes(2, "little") + h.encode()
    with zipfile.ZipFile(p, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        with z.open("m.npy", "w", force_zip64=True) as f:
            f.write(head)
            chunk, left = bytes(8 << 20), n * 8
            while left > 0:
                f.write(chunk[:min(left, len(chunk))])
                left -= len(chunk)
        b = io.BytesIO()
        np.save(b, np.zeros((3, 24)))
        z.writestr("g.npy", b.getvalue())
    return p


def database(d: Path, rows: int) -> Path:
    """r3-topodroid-many-rows.py's database with ``rows`` rows of one calibration."""
    p = d / f"td{rows}.sqlite"
    shutil.copy(ROOT / "tests/data/formats/topodroid-device10.sqlite", p)
    c = sqlite3.connect(p)
    c.execute("INSERT INTO calibs (id, name) VALUES (100, 'bigone')")
    c.execute(f"WITH RECURSIVE r(x) AS (SELECT 1 UNION ALL SELECT x+1 FROM r WHERE x < {rows}) "
              "INSERT INTO gms (calibId, id, gx,gy,gz,mx,my,mz,grp) SELECT 100, x, x%30000, "
              "(x*7)%30000, (x*13)%30000, (x*17)%30000, (x*19)%30000, (x*23)%30000, x/4 FROM r")
    c.commit()
    c.execute("VACUUM")
    c.close()
    return p


def measure(kind: str, path: Path, d: Path) -> tuple[float, float, str]:
    """Peak RSS (MB), seconds and outcome of reading ``path`` in a fresh process."""
    out = subprocess.run([sys.executable, "-c", CHILD, kind, str(path), str(d / "s.sqlite")],
                         capture_output=True, text=True, check=True).stdout.split(" ", 2)
    (d / "s.sqlite").unlink(missing_ok=True)
    return int(out[0]) / 1024, float(out[1]), out[2].strip()


def main() -> None:
    """Print one table row per input."""
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"(this process, numpy and distoxcal imported: {base:.0f} MB)")
    print("| input | size | peak RSS | seconds | outcome |")
    print("|---|---|---|---|---|")
    worst = 0.0
    with tempfile.TemporaryDirectory() as t:
        d = Path(t)
        inputs: list[tuple[str, str, Path]] = [
            (f, "load", filled(f, d)) for f, spec in FORMATS.items() if spec.write is not None]
        inputs += [("sap5-npz", "load", npz(d)), ("npz zip bomb (2.4 GB inflated)", "load",
                                                  bomb(d))]
        rows = 440_000
        db = database(d, rows)
        inputs += [(f"TopoDroid database, {rows} rows", "db", db)]
        big = d / "over.json"
        with open(big, "wb") as f:
            f.write(json.dumps({"mag": [[1, 2, 3]] * 10}).encode()[:-1])
            f.truncate(28 * 1024 * 1024)
        inputs += [("28 MB file (over the limit)", "load", big),
                   ("134 MB database (over the limit)", "db", database(d, 3_000_000))]
        for label, kind, path in inputs:
            rss, secs, what = measure(kind, path, d)
            size = path.stat().st_size / 1024 / 1024
            if size <= MAX_FILE / 1024 / 1024:
                worst = max(worst, rss)
            print(f"| {label} | {size:.1f} MB | {rss:.0f} MB | {secs:.2f} | {what} |",
                  flush=True)
    print(f"\nworst peak for an input of at most 20 MB: {worst:.0f} MB (target {LIMIT_MB} MB)")


if __name__ == "__main__":
    main()
