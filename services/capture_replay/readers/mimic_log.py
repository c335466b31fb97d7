"""The project's own recordings (MCAP of bus messages, shared.recording) back to a SkeletonSequence."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shared.errors import RecordingError
from shared.messages import FootContacts, SkeletonFrame
from shared.recording import read_messages
from shared.skeleton import HandConfidence, HandState, SkeletonSequence

_HAND = {s.name.lower(): s.value for s in HandState}
_CONF = {s.name.lower(): s.value for s in HandConfidence}


def read_mimic_log(path: str | Path, *, body: int | None = None) -> SkeletonSequence:
    """Skeleton frames (and foot contacts, when logged) of an MCAP recording.

    Times are the frames' capture stamps (header.origin_stamp_s) re-zeroed at the first frame.
    With several bodies in the log, ``body`` picks one (default: the body with the most frames).
    """
    path = Path(path)
    frames: list[SkeletonFrame] = []
    contacts: dict[int, tuple[bool, bool]] = {}
    for logged in read_messages(path, topics=["capture/skeleton", "capture/contacts"]):
        if isinstance(logged.message, SkeletonFrame):
            frames.append(logged.message)
        elif isinstance(logged.message, FootContacts):
            contacts[logged.message.frame_index] = (logged.message.left, logged.message.right)
    if not frames:
        raise RecordingError(path, "file", "no capture/skeleton messages in this recording")
    ids = [f.body_id for f in frames]
    if body is None:
        body = max(set(ids), key=ids.count)
    elif body not in ids:
        raise RecordingError(path, "file", f"no body {body}; bodies in the file: {sorted(set(ids))}")
    frames = [f for f in frames if f.body_id == body]
    times = np.array([f.header.origin_stamp_s for f in frames])
    order = np.argsort(times, kind="stable")
    frames = [frames[i] for i in order]
    times = times[order] - times[order[0]]
    keep = np.concatenate([[True], np.diff(times) > 0])  # a frame logged twice keeps its first copy
    frames = [f for f, k in zip(frames, keep) if k]
    have_contacts = bool(contacts) and all(f.frame_index in contacts for f in frames)
    return SkeletonSequence(
        positions=np.stack([f.positions() for f in frames]),
        tracking=np.stack([f.tracking_states() for f in frames]),
        times=times[keep],
        hand_left=np.array([_HAND[f.hand_left] for f in frames]),
        hand_right=np.array([_HAND[f.hand_right] for f in frames]),
        hand_left_confidence=np.array([_CONF[f.hand_left_confidence] for f in frames]),
        hand_right_confidence=np.array([_CONF[f.hand_right_confidence] for f in frames]),
        contacts=np.array([contacts[f.frame_index] for f in frames]) if have_contacts else None,
        body_id=body,
        source=str(path),
        extras={"frame_index": [f.frame_index for f in frames], "bodies": {i: ids.count(i) for i in sorted(set(ids))}},
    )
