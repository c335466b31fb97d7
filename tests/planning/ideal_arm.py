"""A test double of the Jaco2 for the planning contract test: it is wherever it was last commanded.

Publishes ``jaco2/state`` at 100 Hz with the last command's positions and velocities (zero
velocity before the first command), so the service's reach measurement has an exact answer:
forward kinematics of the last setpoint. The end-to-end test (tests/reach/test_reach_cli.py)
uses the real simulation instead.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import zenoh

from shared import codec
from shared.messages import JointCommand, RobotState
from shared.robots.jaco2 import JACO2_JOINTS


class IdealArm:
    def __init__(self, session: zenoh.Session, root: str, start: np.ndarray, rate_hz: float = 100.0) -> None:
        self.positions = np.asarray(start, dtype=float).copy()
        self.velocities = np.zeros(6)
        self.commands: list[JointCommand] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._period = 1.0 / rate_hz
        self._pub = session.declare_publisher(f"{root}/jaco2/state", encoding=zenoh.Encoding(codec.encoding_of(RobotState)))
        self._sub = session.declare_subscriber(f"{root}/jaco2/command", self._on_command)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _on_command(self, sample: zenoh.Sample) -> None:
        command = codec.decode(sample.payload.to_bytes(), JointCommand)
        order = [command.names.index(n) for n in JACO2_JOINTS]
        with self._lock:
            self.commands.append(command)
            self.positions = np.asarray(command.positions)[order]
            self.velocities = np.asarray(command.velocities)[order] if command.velocities is not None else np.zeros(6)

    def _run(self) -> None:
        seq = 0
        while not self._stop.wait(self._period):
            with self._lock:
                q, v = self.positions.tolist(), self.velocities.tolist()
            state = RobotState.build(seq=seq, source="ideal-arm/test", robot="jaco2", sim_time_s=seq * self._period,
                                     names=JACO2_JOINTS, positions=tuple(q), velocities=tuple(v))
            self._pub.put(codec.encode(state))
            seq += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._sub.undeclare()
        self._pub.undeclare()
