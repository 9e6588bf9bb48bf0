"""A simulated instrument of each family, served on a pseudo-terminal or as a fake GATT link.

>>> from distoxcal.device.sim import SimulatedInstrument, simulated_shots
>>> sim = SimulatedInstrument("x310", shots=simulated_shots(1))
>>> sim.pending  # G and M packets of 56 shots
112
"""

from distoxcal.device.sim.fake_gatt import FakeGattClient, fake_client_factory
from distoxcal.device.sim.faults import Faults
from distoxcal.device.sim.instrument import DEFAULT_FIRMWARE, DEFAULT_SERIAL, SimulatedInstrument
from distoxcal.device.sim.pty_server import PtyServer
from distoxcal.device.sim.shots_source import rows, simulated_shots, simulated_truth

__all__ = [
    "DEFAULT_FIRMWARE",
    "DEFAULT_SERIAL",
    "FakeGattClient",
    "Faults",
    "PtyServer",
    "SimulatedInstrument",
    "fake_client_factory",
    "rows",
    "simulated_shots",
    "simulated_truth",
]
