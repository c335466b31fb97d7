"""motion-mapping on the bus: skeleton frames in; NAO joint targets, support mode and walk commands out."""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from services.motion_mapping.contract import CONTRACT, Settings
from services.motion_mapping.mapper import MapperSettings, MotionMapper
from services.motion_mapping.locomotion import LocomotionSettings
from services.motion_mapping.mode_switch import ModeSwitchSettings, SupportMode
from shared.bus import Node
from shared.messages import FootContacts, SkeletonFrame
from shared.robots import nao
from shared.service import service_node
from shared.skeleton import HandState

log = logging.getLogger("mimic.motion-mapping")
MODE_NAMES = {SupportMode.DOUBLE: "double", SupportMode.SINGLE_LEFT: "left", SupportMode.SINGLE_RIGHT: "right", SupportMode.WALKING: "walking"}
_HANDS = {s.name.lower(): s.value for s in HandState}


class MotionMapping:
    """Keeps one mapper per body stream; restarts it when a new replay (or body) begins."""

    def __init__(self, node: Node, settings: Settings) -> None:
        self.node, self.settings = node, settings
        mode = ModeSwitchSettings(locomotion=LocomotionSettings(heading_window_s=settings.heading_window_s))
        self.mapper = MotionMapper(nao.joint_limits(), MapperSettings(method=settings.method, upper_frame_blend=settings.upper_frame_blend,
                                                                      mode=mode))
        node.detail["mapping"] = {"method": settings.method, "upper_frame_blend": settings.upper_frame_blend,
                                  "heading_window_s": settings.heading_window_s}
        self.targets = node.publisher("nao/targets")
        self.mode = node.publisher("nao/mode")
        self.walk = node.publisher("nao/walk")
        self._contacts: tuple[float, FootContacts] | None = None
        self._lock = threading.Lock()
        self._last: SkeletonFrame | None = None
        self._mode_sent = 0.0
        self._previous_mode = "double"

    def on_contacts(self, message: FootContacts) -> None:
        with self._lock:
            self._contacts = (time.monotonic(), message)

    def _fresh_contacts(self) -> tuple[bool, bool] | None:
        with self._lock:
            if not self.settings.use_contacts or self._contacts is None:
                return None
            received, message = self._contacts
        if time.monotonic() - received > self.settings.contacts_max_age_s:
            return None
        return (message.left, message.right)

    def _restart_needed(self, frame: SkeletonFrame) -> bool:
        last = self._last
        return last is not None and (
            frame.body_id != last.body_id
            or frame.frame_index < last.frame_index
            or frame.header.origin_stamp_s - last.header.origin_stamp_s > self.settings.restart_gap_s
        )

    def on_skeleton(self, frame: SkeletonFrame) -> None:
        if self._restart_needed(frame):
            log.info("new capture stream (body %d, frame %d): mapper restarted", frame.body_id, frame.frame_index)
            self.mapper.reset()
        self._last = frame
        origin = frame.header.origin_stamp_s
        out = self.mapper.step(
            frame.positions(),
            origin,
            tracking=frame.tracking_states(),
            hands=(_HANDS[frame.hand_left], _HANDS[frame.hand_right]),
            contacts=self._fresh_contacts(),
        )
        held = [f"{chain}: a point is missing or not tracked" for chain in out.held]
        held += [f"{joint}: out of the Euler mapper's range, not sent" for joint in out.neglected]
        if out.legs_filtered:
            held.append(f"legs: {out.legs_filtered}")
        names = tuple(out.angles)
        positions = np.asarray([out.angles[n] for n in names])
        if not np.isfinite(positions).all():  # the mapper guarantees finite output; a bug must not reach the robot
            self.node.error(f"mapper produced non-finite targets at frame {frame.frame_index}; frame dropped")
            return
        self.targets.send(origin_stamp_s=origin, frame_index=frame.frame_index, names=names, positions=tuple(positions.tolist()),
                          held_chains=tuple(held), mapper=self.settings.method.replace("_", "-"), torso_tilt=out.torso_tilt)
        mode = MODE_NAMES[out.mode]
        now = time.monotonic()
        if out.change is not None or now - self._mode_sent >= self.settings.mode_period_s:
            previous = MODE_NAMES[out.change.previous] if out.change is not None else mode
            reason = out.change.reason if out.change is not None else "unchanged"
            self.mode.send(origin_stamp_s=origin, frame_index=frame.frame_index, mode=mode, previous=previous,
                           changed=out.change is not None, reason=reason)
            self._mode_sent = now
        if out.walk is not None:
            step = out.walk
            self.walk.send(origin_stamp_s=origin, frame_index=frame.frame_index, dx_m=step.dx_m, dy_m=step.dy_m, dtheta_rad=step.omega_rad)


def main(settings: Settings) -> None:
    with service_node(CONTRACT, settings) as node:
        service = MotionMapping(node, settings)
        node.subscribe("capture/contacts", service.on_contacts)
        node.subscribe("capture/skeleton", service.on_skeleton)
        node.ready()
        node.wait()
