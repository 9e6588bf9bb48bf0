"""Shared pieces of the instrument-check tests: an instrument of the store calibrated from a
simulated caver's 56 shots (the standard design, by itself), and the simulated instrument that
then takes the check's shots with the same true calibration."""

from __future__ import annotations

from typing import Any

from distoxcal.device.sim import SimulatedInstrument
from distoxcal.device.sim.caver import Caver
from distoxcal.device.sim.check_caver import CheckCaver
from distoxcal.shots import Shots
from distoxcal.store import Store
from distoxcal.workflow import compute


def calibrated(st: Store, family: str, caver: Caver, name: str = "mine") -> Any:
    """``name`` in the store, of ``family``, with a calibration computed from 56 shots the
    caver takes (14 directions x 4 rolls): its stored result."""
    st.add_instrument(name, family=family)
    two = caver.second is not None
    cal = st.new_calibration(f"{name}-cal", instrument=name, sensors=2 if two else 1)
    taken = [caver.take() for _ in range(56)]
    shots = Shots.from_arrays([r for r, _ in taken],
                              raw2=[r2 for _, r2 in taken] if two else None)
    seqs = st.add_shots(cal.id, shots)
    st.set_groups(cal.id, {s: k // 4 + 1 for k, s in enumerate(seqs)})
    return compute(st, cal.id, algorithm="auto", groups="file")


def checking_instrument(family: str, caver: Caver, spec: str = "fore-back", *,
                        interval: float | None = 0.02, seed: int = 3
                        ) -> tuple[SimulatedInstrument, CheckCaver]:
    """A simulated instrument of ``family`` whose shots are the check protocol's, taken by
    ``caver`` (same truth as its calibration): a new shot every ``interval`` seconds in
    calibration mode (None: on a remote trigger only)."""
    cc = CheckCaver(caver, spec, seed=seed)
    sim = SimulatedInstrument(family, shots=cc, shot_interval=interval or 3600.0,
                              retransmit=0.05)
    return sim, cc
