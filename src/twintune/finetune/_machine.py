"""The axis as a commissioning engineer meets it: machine data, experiments and measurements.

Fine Tune treats the twin as a black box. It knows what is on the nameplates and in the CNC's
machine parameters (``MachineData``: torque constant, pitch and gear, sampling times, current
and speed limits, the present hysteresis setting) and it can run experiments, recording what the
drive and the CNC's oscilloscope record. It never sees the inertias, the stiffness, the
friction or the backlash: it measures them.

``TwinMachine`` is that boundary around a ``Twin``: two experiments, each counted, returning
only measured signals.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..references import Reference
from ..twin import Gains, Twin, TwinConfig

__all__ = ["MachineData", "VelocityTest", "ReferenceRun", "Machine", "TwinMachine"]


@dataclass(frozen=True)
class MachineData:
    """What a technician knows without measuring (SI units)."""

    K_t: float  # motor torque constant from the motor's data sheet (N m/A)
    r_t: float  # table travel per motor radian from pitch and gear (m/rad)
    T_s1: float  # position-loop period (s)
    T_s2: float  # velocity-loop period (s)
    I_max: float  # drive current limit (A)
    omega_max: float  # speed limit of the velocity command (rad/s)
    encoder_counts: int  # motor encoder resolution (counts/rev)
    f_H: float  # the hysteresis presently set in the CNC (rad/s)
    e_max: float  # following-error limit set in the CNC (m)

    @classmethod
    def from_config(cls, config: TwinConfig, f_H: float = 0.128) -> MachineData:
        a, c = config.axis, config.control
        return cls(
            K_t=a.K_t,
            r_t=a.r_t,
            T_s1=c.T_s1,
            T_s2=c.T_s2,
            I_max=a.I_max,
            omega_max=c.omega_max,
            encoder_counts=config.sensing.encoder_counts,
            f_H=f_H,
            e_max=c.e_max,
        )


@dataclass(frozen=True)
class VelocityTest:
    """A drive's recording of a velocity-loop test, at T_s2: commanded speed and current,
    the injected current, and the speed the encoder measures (SI units)."""

    t: np.ndarray
    w_cmd: np.ndarray
    i_inject: np.ndarray
    i_cmd: np.ndarray
    w_meas: np.ndarray
    completed: bool


@dataclass(frozen=True)
class ReferenceRun:
    """A CNC oscilloscope's recording of a programme run, at T_s1 (SI units): the set-point,
    the scale's position and the following error, the motor encoder's position, the
    velocity command and the current command."""

    t: np.ndarray
    x_ref: np.ndarray
    v_ref: np.ndarray
    x_scale: np.ndarray
    error: np.ndarray
    x_motor: np.ndarray
    w_cmd: np.ndarray
    i_cmd: np.ndarray
    aborted: bool


class Machine(Protocol):
    """What Fine Tune may do with an axis."""

    data: MachineData
    experiments: int

    def velocity_test(
        self, w_cmd: np.ndarray, Kp_vel: float, Ki_vel: float, i_inject: np.ndarray
    ) -> VelocityTest: ...

    def run(self, gains: Gains, reference: Reference) -> ReferenceRun: ...


class TwinMachine:
    """A ``Twin`` behind the ``Machine`` boundary; ``experiments`` counts what was run.

    ``seed`` fixes the measurement noise of the programme runs (each run draws its own
    realization from it, in order), so the whole procedure is deterministic for a seed.
    """

    def __init__(self, twin: Twin, *, f_H: float = 0.128, seed: int = 0) -> None:
        self.__twin = twin
        self.data = MachineData.from_config(twin.config, f_H=f_H)
        self.experiments = 0
        self._seeds = np.random.SeedSequence(seed)

    def velocity_test(
        self, w_cmd: np.ndarray, Kp_vel: float, Ki_vel: float, i_inject: np.ndarray
    ) -> VelocityTest:
        self.experiments += 1
        tr = self.__twin.velocity_loop_response(
            w_cmd, Kp_vel, Ki_vel, i_inject=i_inject, f_H=self.data.f_H
        )
        n = tr.t.size
        return VelocityTest(
            t=tr.t,
            w_cmd=tr.w_cmd,
            i_inject=np.asarray(i_inject)[:n].copy(),
            i_cmd=tr.i_cmd,
            w_meas=tr.w_meas,
            completed=tr.completed,
        )

    def run(self, gains: Gains, reference: Reference) -> ReferenceRun:
        self.experiments += 1
        seed = int(self._seeds.spawn(1)[0].generate_state(1)[0])
        res = self.__twin.simulate(gains, reference, seed=seed)
        tr = res.traces
        return ReferenceRun(
            t=tr.t,
            x_ref=tr.x_ref,
            v_ref=tr.v_ref,
            x_scale=tr.x_ref - tr.error,
            error=tr.error,
            x_motor=tr.x_motor,
            w_cmd=tr.w_cmd,
            i_cmd=tr.i_cmd,
            aborted=res.metrics.aborted,
        )
