"""A run log (MCAP of bus messages) read into aligned numpy arrays, one track per NAO-imitation topic."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from services.evaluation.similarity import LINKS
from shared.errors import RecordingError
from shared.messages import JointTargets
from shared.recording import LoggedMessage, read_messages
from shared.robots.nao import NAO_JOINTS

#: the topics a run report reads
RUN_TOPICS: tuple[str, ...] = (
    "capture/skeleton", "capture/contacts", "nao/targets", "nao/mode", "nao/walk", "nao/command", "nao/state",
    "nao/similarity",
)
_JOINT = {n: i for i, n in enumerate(NAO_JOINTS)}
_LINK = {n: i for i, n in enumerate(LINKS)}


@dataclass(frozen=True)
class Headers:
    """Header fields of one topic's messages, in log order.

    Attributes:
        seq: per-publisher sequence numbers; stamp_s: when each was made [s, Unix];
        origin_s: stamp of the capture frame it descends from [s, Unix]; log_s: log time [s];
        source: publisher name per message.
    """

    seq: np.ndarray
    stamp_s: np.ndarray
    origin_s: np.ndarray
    log_s: np.ndarray
    source: np.ndarray

    def __len__(self) -> int:
        return len(self.seq)


def _headers(logged: list[LoggedMessage]) -> Headers:
    hs = [m.message.header for m in logged]
    return Headers(
        seq=np.array([h.seq for h in hs], dtype=np.int64),
        stamp_s=np.array([h.stamp_s for h in hs], dtype=float),
        origin_s=np.array([h.origin_stamp_s for h in hs], dtype=float),
        log_s=np.array([m.log_time_s for m in logged], dtype=float),
        source=np.array([h.source for h in hs], dtype=object),
    )


def _joint_matrix(rows: list[tuple[tuple[str, ...], tuple[float, ...]]]) -> np.ndarray:
    """(T, 26) angles in NAO_JOINTS order; NaN where a message did not name the joint."""
    out = np.full((len(rows), len(NAO_JOINTS)), np.nan)
    cols: dict[tuple[str, ...], np.ndarray] = {}
    for t, (names, values) in enumerate(rows):
        idx = cols.get(names)
        if idx is None:
            idx = cols[names] = np.array([_JOINT[n] for n in names], dtype=np.int64)
        if len(idx):
            out[t, idx] = values
    return out


def _link_matrix(dicts: list[dict[str, float]]) -> np.ndarray:
    out = np.full((len(dicts), len(LINKS)), np.nan)
    for t, d in enumerate(dicts):
        for name, value in d.items():
            if name in _LINK:
                out[t, _LINK[name]] = value
    return out


@dataclass(frozen=True)
class Track:
    """One topic: its headers and named (T, ...) arrays (``fields``), T = number of messages."""

    topic: str
    headers: Headers
    fields: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.headers)

    def __getattr__(self, name: str) -> np.ndarray:
        fields = self.__dict__.get("fields", {})
        if name in fields:
            return fields[name]
        raise AttributeError(f"track {self.__dict__.get('topic')!r} has no field {name!r}; fields: {sorted(fields)}")


def _fields(topic: str, logged: list[LoggedMessage]) -> dict[str, np.ndarray]:
    ms = [m.message for m in logged]
    n = len(ms)
    if topic == "capture/skeleton":
        return {
            "frame_index": np.array([m.frame_index for m in ms], dtype=np.int64),
            "body_id": np.array([m.body_id for m in ms], dtype=np.int64),
            "positions": np.array([m.positions_camera for m in ms], dtype=float).reshape(n, 25, 3),
            "tracking": np.array([m.tracking_states() for m in ms], dtype=np.int8).reshape(n, 25),
        }
    if topic == "capture/contacts":
        return {
            "frame_index": np.array([m.frame_index for m in ms], dtype=np.int64),
            "left": np.array([m.left for m in ms], dtype=bool),
            "right": np.array([m.right for m in ms], dtype=bool),
        }
    if topic == "nao/targets":
        held = np.empty(n, dtype=object)
        held[:] = [tuple(m.held_chains) for m in ms]
        return {
            "frame_index": np.array([m.frame_index for m in ms], dtype=np.int64),
            "positions": _joint_matrix([(m.names, m.positions) for m in ms]),
            "held_chains": held,
            # the legs held in double support before a switch (the filter strategy, seed 2 §4.2-4.3) or
            # for want of tracked points; not while the person is down, which is no mode switch
            "legs_held": np.array([any("leg" in c and JointTargets.LEGS_DOWN not in c for c in m.held_chains) for m in ms], dtype=bool),
        }
    if topic == "nao/mode":
        return {
            "frame_index": np.array([m.frame_index for m in ms], dtype=np.int64),
            "mode": np.array([m.mode for m in ms], dtype=object),
            "previous": np.array([m.previous for m in ms], dtype=object),
            "changed": np.array([m.changed for m in ms], dtype=bool),
            "reason": np.array([m.reason for m in ms], dtype=object),
        }
    if topic == "nao/walk":
        return {
            "frame_index": np.array([m.frame_index for m in ms], dtype=np.int64),
            "dx_m": np.array([m.dx_m for m in ms], dtype=float),
            "dy_m": np.array([m.dy_m for m in ms], dtype=float),
            "dtheta_rad": np.array([m.dtheta_rad for m in ms], dtype=float),
        }
    if topic == "nao/command":
        return {
            "positions": _joint_matrix([(m.names, m.positions) for m in ms]),
            "velocities": _joint_matrix([(m.names, m.velocities or (np.nan,) * len(m.names)) for m in ms]),
        }
    if topic == "nao/state":
        polygons = np.empty(n, dtype=object)
        polygons[:] = [m.polygon() for m in ms]
        return {
            "sim_time_s": np.array([m.sim_time_s for m in ms], dtype=float),
            "positions": _joint_matrix([(m.names, m.positions) for m in ms]),
            "velocities": _joint_matrix([(m.names, m.velocities) for m in ms]),
            "base_pos": np.array([m.base.position if m.base else (np.nan,) * 3 for m in ms], dtype=float).reshape(n, 3),
            "base_quat": np.array([m.base.quaternion if m.base else (np.nan,) * 4 for m in ms], dtype=float).reshape(n, 4),
            "com": np.array([m.com_world if m.com_world else (np.nan,) * 3 for m in ms], dtype=float).reshape(n, 3),
            "polygon": polygons,
            "contact_left": np.array([m.contact_left for m in ms], dtype=bool),
            "contact_right": np.array([m.contact_right for m in ms], dtype=bool),
            "fallen": np.array([m.fallen for m in ms], dtype=bool),
        }
    if topic == "nao/similarity":
        return {
            "frame_index": np.array([m.frame_index for m in ms], dtype=np.int64),
            "against": np.array([m.against for m in ms], dtype=object),
            "mode": np.array([m.mode for m in ms], dtype=object),
            "wbf": np.array([m.wbf for m in ms], dtype=float),
            "llf": np.array([m.llf for m in ms], dtype=float),
            "wbf_links": _link_matrix([m.wbf_links for m in ms]),
            "llf_links": _link_matrix([m.llf_links for m in ms]),
        }
    raise KeyError(f"no track layout for topic {topic!r}; run topics are: {', '.join(RUN_TOPICS)}")


@dataclass(frozen=True)
class RunLog:
    """Every run topic of one log as a Track (empty when the topic is absent), plus where it came from."""

    path: Path
    tracks: dict[str, Track]

    def __getitem__(self, topic: str) -> Track:
        if topic not in self.tracks:
            raise KeyError(f"unknown run topic {topic!r}; run topics are: {', '.join(RUN_TOPICS)}")
        return self.tracks[topic]

    @property
    def t0_s(self) -> float:
        """First capture stamp (else the first stamp of any topic) [s, Unix]: zero of every table's time axis."""
        sk = self.tracks["capture/skeleton"]
        if len(sk):
            return float(sk.headers.stamp_s.min())
        stamps = [t.headers.stamp_s.min() for t in self.tracks.values() if len(t)]
        return float(min(stamps)) if stamps else 0.0


def load_run(path: str | Path) -> RunLog:
    """Read the run topics of ``path`` (other topics are skipped).

    Raises:
        RecordingError: unreadable file (from shared.recording) or a log with no run topic at all.
    """
    path = Path(path)
    buckets: dict[str, list[LoggedMessage]] = defaultdict(list)
    for logged in read_messages(path, topics=list(RUN_TOPICS)):
        if logged.topic in ("nao/state", "nao/command") and logged.message.robot != "nao":
            continue
        buckets[logged.topic].append(logged)
    if not buckets:
        raise RecordingError(path, "file", f"no message on any run topic ({', '.join(RUN_TOPICS)})")
    tracks = {topic: Track(topic, _headers(buckets[topic]), _fields(topic, buckets[topic])) for topic in RUN_TOPICS}
    return RunLog(path, _unroll_passes(tracks))


def _capture_stamps(h: Headers) -> np.ndarray:
    """Each message's capture stamp: its origin, else (no origin recorded) its own stamp [s]."""
    return np.where(np.isfinite(h.origin_s) & (h.origin_s > 0), h.origin_s, h.stamp_s)


def _unroll_passes(tracks: dict[str, Track]) -> dict[str, Track]:
    """Frame indices made unique across restarts of the capture's numbering: a looped replay's passes
    (``mimic imitate --passes N``, ``mimic replay --loop``) or two recordings in one log each count
    from their first frame again, and the report keys its frames by index, so every pass after the
    first was dropped as a repeat (only the first pass was judged while falls, switches and the CoM
    margin counted all). A pass starts at the capture stamp where the skeleton's frame index falls;
    every message of pass p (by its origin stamp: the capture frame it descends from) gets
    ``frame_index + p * stride``, stride = the largest capture frame index + 1."""
    sk = tracks["capture/skeleton"]
    if len(sk) < 2:
        return tracks
    captured = _capture_stamps(sk.headers)  # the same clock for the pass starts and every message (a frame's
    order = np.argsort(captured, kind="stable")  # stamp is ~0.1 ms after its origin: mixed, a pass's first frame fell in the one before)
    restarts = np.flatnonzero(np.diff(sk.frame_index[order]) < 0) + 1
    if not len(restarts):
        return tracks
    starts = captured[order][restarts]
    stride = int(sk.frame_index.max()) + 1
    out = {}
    for topic, track in tracks.items():
        if "frame_index" not in track.fields or not len(track):
            out[topic] = track
            continue
        h = track.headers
        passes = np.searchsorted(starts, _capture_stamps(h), side="right")
        out[topic] = Track(topic, h, {**track.fields, "frame_index": track.frame_index + passes * stride})
    return out
