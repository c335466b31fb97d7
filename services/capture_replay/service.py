"""capture-replay on the bus: replays recordings onto ``capture/skeleton`` (and ``capture/contacts``)."""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

from services.capture_replay.contract import CONTRACT, ReplayOptions, Settings
from services.capture_replay.readers import MULTI_BODY_READERS, read_recording
from services.capture_replay.replayer import Emission, replay
from shared.bus import Node
from shared.errors import MimicError, RequestError, reason
from shared.messages.skeleton import confidence_name, hand_state_name, tracking_name
from shared.service import service_node

log = logging.getLogger("mimic.capture-replay")


class CaptureReplay:
    """One replay at a time on its own thread; a new request stops the running one."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.skeleton = node.publisher("capture/skeleton")
        self.contacts = node.publisher("capture/contacts")
        self.status = node.publisher("capture/status")
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.finished = threading.Event()

    def start(self, options: ReplayOptions) -> dict:
        """Read the recording (errors go back to the caller) and start playing it."""
        seq = read_recording(options.path, body=options.body)
        self.stop()
        with self._lock:
            self._stop = threading.Event()
            self.finished.clear()
            self._thread = threading.Thread(target=self._play, args=(seq, options, self._stop), daemon=True, name="replay")
            self._thread.start()
        return {"replay_id": options.replay_id, "frames": len(seq), "duration_s": seq.duration_s, "rate_hz": seq.rate_hz,
                # the body read from a multi-body file (the reader's rule, or options.body); None for one-subject formats
                "body_id": seq.body_id if Path(options.path).suffix.lower() in MULTI_BODY_READERS else None,
                "instance": self.node.settings.instance}  # whose liveliness token `mimic replay` watches

    def stop(self) -> dict:
        with self._lock:
            thread, self._thread = self._thread, None
            self._stop.set()
        if thread is not None:
            thread.join(timeout=5.0)
        return {"stopped": thread is not None}

    def _play(self, seq, options: ReplayOptions, stop: threading.Event) -> None:
        total = len(seq) if not options.timing.loop else 0
        self._status(options, "started", 0, total, f"{len(seq)} frames at {seq.rate_hz:.1f} Hz from {seq.source}")
        last_status = time.monotonic()
        sent = 0

        def emit(e: Emission) -> None:
            nonlocal sent, last_status
            stamp = time.time()
            self.skeleton.send(
                origin_stamp_s=stamp,
                body_id=seq.body_id,
                frame_index=e.index,
                positions_camera=tuple(e.positions.ravel().tolist()),
                tracking=tuple(tracking_name(s) for s in e.tracking),
                hand_left=hand_state_name(e.hand_left),
                hand_left_confidence=confidence_name(e.hand_left_confidence),
                hand_right=hand_state_name(e.hand_right),
                hand_right_confidence=confidence_name(e.hand_right_confidence),
            )
            if e.contacts is not None:
                self.contacts.send(origin_stamp_s=stamp, frame_index=e.index, left=e.contacts[0], right=e.contacts[1])
            sent += 1
            if time.monotonic() - last_status >= 1.0:
                last_status = time.monotonic()
                self._status(options, "playing", sent, total)

        try:
            result = replay(seq, emit, timing=options.timing, noise=options.noise, seed=options.seed, stop=stop)
        except MimicError as exc:
            self.node.error(f"replay {options.replay_id} failed: {exc}")
            self._status(options, "failed", sent, total, str(exc))
        else:
            state = "stopped" if result.stopped else "finished"
            self._status(options, state, result.sent, total, f"{result.skipped} late frames skipped")
            log.info("replay %s %s: %d frames sent, %d skipped", options.replay_id, state, result.sent, result.skipped)
        finally:
            self.finished.set()

    def _status(self, options: ReplayOptions, state: str, sent: int, total: int, detail: str = "") -> None:
        self.status.send(replay_id=options.replay_id, state=state, path=options.path, frames_sent=sent, frames_total=total, detail=detail)


def main(settings: Settings) -> None:
    with service_node(CONTRACT, settings) as node:
        service = CaptureReplay(node)

        def on_replay(body: dict) -> dict:
            try:
                options = ReplayOptions.model_validate(body)
            except ValueError as exc:
                raise RequestError(f"invalid replay options: {reason(exc)}") from None
            return service.start(options)

        node.request("replay", on_replay)
        node.request("stop", lambda body: service.stop())
        node.ready()
        startup = settings.startup_replay()
        if startup is not None:
            log.info("replaying %s", startup.path)
            service.start(startup)
            if settings.exit_when_done:
                while not node.stopping and not service.finished.wait(0.1):
                    pass
                service.stop()
                return
        node.wait()
        service.stop()
