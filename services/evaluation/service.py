"""evaluation on the bus: person (skeleton) vs robot (state or targets) -> WBF/LLF per frame."""

from __future__ import annotations

import threading
import time

from services.evaluation.contract import CONTRACT, Settings
from services.evaluation.nao_links import NaoSkeleton, to_camera
from services.evaluation.similarity import LINKS, align_lower_torso, similarity
from shared.bus import Node
from shared.messages import JointTargets, RobotState, SkeletonFrame, SupportMode
from shared.service import service_node


class Evaluation:
    """Pairs each skeleton frame with the newest robot pose and publishes the similarity."""

    def __init__(self, node: Node, settings: Settings) -> None:
        self.node, self.settings = node, settings
        self.robot = NaoSkeleton.default()
        self.out = node.publisher("nao/similarity")
        self._lock = threading.Lock()
        self._state: tuple[float, RobotState] | None = None
        self._targets: JointTargets | None = None
        self._mode = "double"

    def on_state(self, message: RobotState) -> None:
        if message.robot != "nao":  # a Jaco2's state on the NAO's topic would be judged as a NAO pose
            self.node.reject(self.node.keys.topic("nao/state"), f"state of robot {message.robot!r}; evaluation judges the nao")
            return
        with self._lock:
            self._state = (time.monotonic(), message)

    def on_targets(self, message: JointTargets) -> None:
        with self._lock:
            self._targets = message

    def on_mode(self, message: SupportMode) -> None:
        self._mode = message.mode

    def _robot_pose(self) -> tuple[str, dict[str, float], tuple[float, float, float, float] | None] | None:
        with self._lock:
            state, targets = self._state, self._targets
        fresh = state is not None and time.monotonic() - state[0] <= self.settings.state_max_age_s
        if self.settings.against in ("state", "auto") and fresh:
            s = state[1]
            return "state", dict(zip(s.names, s.positions)), None if s.base is None else s.base.quaternion
        if self.settings.against in ("targets", "auto") and targets is not None:
            return "targets", targets.as_dict(), None
        return None

    def on_skeleton(self, frame: SkeletonFrame) -> None:
        pose = self._robot_pose()
        if pose is None:
            return
        against, angles, base = pose
        robot = to_camera(self.robot.pose(angles, base_wxyz=base))
        human = frame.positions()
        if against == "targets":  # no robot: the mapping alone, with the person's lower-torso orientation
            robot = align_lower_torso(robot, human)
        sim = similarity(human, robot)
        self.out.send(
            origin_stamp_s=frame.header.origin_stamp_s,
            frame_index=frame.frame_index,
            against=against,
            mode=self._mode,
            wbf=float(sim.wbf),
            llf=float(sim.llf),
            wbf_links=dict(zip(LINKS, sim.wbf_links.tolist())),
            llf_links=dict(zip(LINKS, sim.llf_links.tolist())),
        )


def main(settings: Settings) -> None:
    with service_node(CONTRACT, settings) as node:
        service = Evaluation(node, settings)
        node.subscribe("nao/state", service.on_state)
        node.subscribe("nao/targets", service.on_targets)
        node.subscribe("nao/mode", service.on_mode)
        node.subscribe("capture/skeleton", service.on_skeleton)
        node.ready()
        node.wait()
