"""Other processes: killed in the middle of an import, or importing at the same time."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

from distoxcal.store import Store

# A worker: imports N random shots into calibration NAME of instrument "I" (appending), and
# after the first batch written says so on stdout, then waits as told (holding the write lock).
WORKER = textwrap.dedent("""
    import sys, time
    import numpy as np
    from distoxcal.shots import Shots
    from distoxcal.store import Store

    db, name, n, seed, pause, barrier = sys.argv[1:7]
    raw = np.random.default_rng(int(seed)).integers(-20000, 20000, size=(int(n), 6))
    shots = Shots.from_arrays(raw, groups=np.full(int(n), int(seed)))
    st = Store(db)
    first = []

    def progress(done, total):
        if not first:
            first.append(done)
            print("batch", done, flush=True)
            time.sleep(float(pause))

    while barrier != "-" and not __import__("os").path.exists(barrier):
        time.sleep(0.01)
    st.import_shots(shots, name=name, instrument="I", create_instrument=True, append=True,
                    progress=progress)
    print("done", flush=True)
""")


def worker(db: Path, name: str, n: int, seed: int, pause: float,
           barrier: str = "-") -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", WORKER, str(db), name, str(n), str(seed),
                             str(pause), barrier], stdout=subprocess.PIPE, text=True)


def count(db: Path, name: str) -> int:
    conn = sqlite3.connect(db)
    n = conn.execute("SELECT count(*) FROM shots s JOIN calibrations c ON c.id = "
                     "s.calibration_id WHERE c.name = ?", (name,)).fetchone()[0]
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()
    return int(n)


def test_sigkill_in_the_middle_of_an_import_leaves_none(tmp_path: Path) -> None:
    db = tmp_path / "s.sqlite"
    with Store(db) as st:
        st.add_instrument("I")
    p = worker(db, "big", 10_000, 1, 60.0)
    assert p.stdout is not None
    assert p.stdout.readline().split() == ["batch", "500"]  # inside the transaction
    os.kill(p.pid, signal.SIGKILL)
    p.communicate()
    assert p.returncode == -signal.SIGKILL
    assert count(db, "big") == 0
    with Store(db) as st:  # the store opens and works afterwards
        assert [c.name for c in st.calibrations()] == []
    p = worker(db, "big", 10_000, 1, 0.0)
    p.communicate()
    assert count(db, "big") == 10_000


def test_sigkill_at_random_times_leaves_none_or_all(tmp_path: Path) -> None:
    db = tmp_path / "s.sqlite"
    with Store(db) as st:
        st.add_instrument("I")
    seen = set()
    # start-up takes about 0.1 s and the import about as long, on this project's machines
    for k, delay in enumerate(np.linspace(0.05, 0.4, 6)):
        p = worker(db, f"c{k}", 10_000, k, 0.0)
        time.sleep(float(delay))
        os.kill(p.pid, signal.SIGKILL)
        p.communicate()
        n = count(db, f"c{k}")
        assert n in (0, 10_000)
        seen.add(n)
    print("kills left", sorted(seen))  # which one each kill gives depends on the speed


def test_two_processes_importing_at_once_lose_nothing(tmp_path: Path) -> None:
    db = tmp_path / "s.sqlite"
    barrier = tmp_path / "go"
    # each holds the write lock for a while after its first batch, so the other must wait
    ps = [worker(db, "shared", 1000, seed, 0.5, str(barrier)) for seed in (1, 2)]
    time.sleep(0.3)
    barrier.touch()
    outs = [p.communicate(timeout=60)[0] for p in ps]
    assert [p.returncode for p in ps] == [0, 0], outs
    assert count(db, "shared") == 2000
    with Store(db) as st:
        t = st.shots("shared")
        assert sorted(t.seq.tolist()) == list(range(1, 2001))
        g = t.shots.groups
        # one process's shots are 1000 consecutive numbers: the imports did not interleave
        assert set(g[:1000].tolist()) in ({1}, {2}) and set(g[1000:].tolist()) in ({1}, {2})
        assert len(st.instruments()) == 1 and len(st.calibrations()) == 1


def test_two_cli_imports_at_once(tmp_path: Path) -> None:
    db = tmp_path / "s.sqlite"
    csv = tmp_path / "shots.csv"
    raw = np.random.default_rng(3).integers(-20000, 20000, size=(1000, 6))
    csv.write_text("gx,gy,gz,mx,my,mz,group\n"
                   + "".join(",".join(map(str, r)) + ",0\n" for r in raw))
    exe = Path(sys.executable).with_name("distoxcal")
    cmd = [str(exe), "--db", str(db), "calib", "import", "--add-instrument", str(csv),
           "--name", "x", "--instrument", "I", "--append", "--force", "--json"]  # one file twice
    ps = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
          for _ in range(2)]
    res = [p.communicate(timeout=60) for p in ps]
    assert [p.returncode for p in ps] == [0, 0], res
    assert count(db, "x") == 2000
