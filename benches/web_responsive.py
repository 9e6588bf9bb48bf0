"""The workbench while a long request runs: it should answer, and stop when told to.

Run from the project root with the built .venv: ``.venv/bin/python benches/web_responsive.py``.
For each case, ``distoxcal ui --no-browser`` is started on a fresh store and sent a long request
(a survey check of ``--legs`` random legs, as ``../shared/data/repro/r3-web-survey-freeze.sh``
sends, up to the largest upload the workbench takes). Once it has run for a second,
``GET /api/version`` is sent every 0.2 s for ``--probe`` seconds, each answer timed (the
workbench answers within milliseconds when idle; a probe still unanswered when the signal goes
counts with its time so far); then the server is sent SIGTERM (or SIGINT), the long request
still running, and the time until the process has ended is measured. A process still alive
after a minute is killed and counted as "> 60 s". Issue 21, item 6: the
survey check froze every other request, and SIGTERM did not stop the server.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx

BIN = Path(sys.executable).parent
GIVE_UP = 60.0


def _survey(path: Path, legs: int, seed: int) -> int:
    rng = random.Random(seed)
    with open(path, "w") as f:
        f.write("from,to,length,azimuth,clino,roll\n")
        for i in range(legs):
            f.write(f"S{i},S{i + 1},10.0,{rng.uniform(0, 360):.2f},"
                    f"{rng.uniform(-30, 30):.2f},0\n")
    return path.stat().st_size


def _start(db: Path) -> tuple[subprocess.Popen[str], str, str]:
    env = {**os.environ, "DISTOXCAL_DB": str(db)}
    proc = subprocess.Popen([str(BIN / "distoxcal"), "ui", "--no-browser"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if "?token=" in line:
            base, token = line.split()[-1].split("/?token=")
            return proc, base, token
    raise RuntimeError("distoxcal ui printed no URL")


def case(legs: int, sig: signal.Signals, probe_s: float, seed: int) -> dict[str, Any]:
    """One run: the long request, the probes, the signal; the figures."""
    with tempfile.TemporaryDirectory(prefix="distoxcal-bench-") as tmp:
        survey = Path(tmp) / "survey.csv"
        size = _survey(survey, legs, seed)
        proc, base, token = _start(Path(tmp) / "store.sqlite")
        head = {"X-Distoxcal-Token": token}
        long: dict[str, Any] = {}

        def send() -> None:
            t = time.perf_counter()
            try:
                with open(survey, "rb") as f:
                    r = httpx.post(base + "/api/checks/survey", headers=head,
                                   files={"file": ("survey.csv", f)}, timeout=GIVE_UP * 5)
                long["status"] = r.status_code
            except httpx.HTTPError as e:
                long["status"] = type(e).__name__
            long["seconds"] = time.perf_counter() - t

        answers: list[float] = []  # each probe's time to answer; a probe left unanswered
        signalled = threading.Event()  # when the signal goes counts as its time so far

        pending: dict[str, float] = {}

        def probe() -> None:
            time.sleep(1.0)
            while not signalled.is_set():
                pending["t"] = t = time.perf_counter()
                with contextlib.suppress(httpx.HTTPError):
                    httpx.get(base + "/api/version", headers=head, timeout=GIVE_UP)
                if not signalled.is_set():
                    answers.append(time.perf_counter() - t)
                    pending.pop("t", None)
                signalled.wait(0.2)

        thread = threading.Thread(target=send, daemon=True)
        prober = threading.Thread(target=probe, daemon=True)
        thread.start()
        prober.start()
        time.sleep(1.0 + probe_s)
        running = thread.is_alive()
        signalled.set()
        t = time.perf_counter()
        unanswered = t - pending["t"] if "t" in pending else None
        proc.send_signal(sig)
        try:
            proc.wait(GIVE_UP)
            stop: float | None = time.perf_counter() - t
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            stop = None
        prober.join(GIVE_UP)
        thread.join(GIVE_UP)
        return {"legs": legs, "mb": size / 1e6, "signal": sig.name, "answers": answers,
                "unanswered": unanswered,
                "running": running, "stop": stop, "code": proc.returncode, **long}


def main() -> None:
    """Print one line per case."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--legs", type=int, nargs="*", default=[12_000, 32_000, 570_000])
    ap.add_argument("--probe", type=float, default=3.0, help="seconds of probing")
    ap.add_argument("--seed", type=int, default=21)
    ap.add_argument("--signals", nargs="*", default=["SIGTERM", "SIGINT"],
                    choices=["SIGTERM", "SIGINT"])
    args = ap.parse_args()
    print(f"{'legs':>8} {'MB':>5} {'signal':>7}  {'version answers (n: median, max)':36} "
          f"{'long still running':18} {'stopped after':14} {'the long request'}")
    for legs in args.legs:
        for sig in (signal.Signals[name] for name in args.signals):
            r = case(legs, sig, args.probe, args.seed)
            a = r["answers"]
            ans = (f"{len(a)}: {statistics.median(a) * 1000:.0f} ms, {max(a) * 1000:.0f} ms"
                   if a else "none")
            if r["unanswered"] is not None:
                ans += f"; 1 waiting {r['unanswered']:.1f} s"
            stop = "> 60 s (killed)" if r["stop"] is None else f"{r['stop']:.2f} s"
            print(f"{legs:>8} {r['mb']:>5.1f} {r['signal']:>7}  {ans:36} "
                  f"{'yes' if r['running'] else 'no':18} {stop:14} "
                  f"{r.get('status')} after {r.get('seconds', float('nan')):.1f} s "
                  f"(exit {r['code']})", flush=True)


if __name__ == "__main__":
    main()
