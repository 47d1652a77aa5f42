"""The industrial Fine Tune procedure, run on the twin as a technician runs it on a machine.

It treats the axis as a black box (``Machine``): it excites and measures, and never reads the
model's true parameters. One module per step:

1. ``_frf``: velocity-loop frequency response by PRBS current injection around a speed offset,
   and a two-mass fit (inertia, anti-resonance, resonance);
2. ``_velocity``: velocity PI by the symmetrical optimum, crossover below half the
   anti-resonance, margins by python-control on the measured response;
3. ``_position``: position gain for a well-damped loop, rounded down to 0.5 (m/min)/mm,
   checked by a step test;
4. ``_reversal``: lost motion from a reversal test, then PP2/PP3 refined watching the peaks;
5. ``_hysteresis``: f_H kept unless the reversal test chatters.
"""

from ._frf import FrequencyResponse, Identification
from ._machine import Machine, MachineData, ReferenceRun, TwinMachine, VelocityTest
from ._procedure import FineTuneResult, FineTuneSettings, StepLog, fine_tune

__all__ = [
    "FineTuneResult",
    "FineTuneSettings",
    "FrequencyResponse",
    "Identification",
    "Machine",
    "MachineData",
    "ReferenceRun",
    "StepLog",
    "TwinMachine",
    "VelocityTest",
    "fine_tune",
]
