"""Per-hop latency of a run from header stamps and origin stamps, and message gaps from sequence numbers.

A hop A -> B pairs each capture frame (origin stamp) with the *first* message of A and of B that
descends from it; its latency is B's stamp minus A's (A = capture: the origin stamp itself). The
first descendant is what matters for response time: a control loop that republishes one target
at 50 Hz repeats the origin, and those repeats are not latency. When B carries no origin A has
(a simulator stamping states with its own clock), the hop falls back to "next": each A message to
the first B stamped at or after it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from services.evaluation.report.load import Headers, RunLog

#: (name, upstream topic or "capture", downstream topic)
HOPS: tuple[tuple[str, str, str], ...] = (
    ("capture_to_targets", "capture", "nao/targets"),
    ("targets_to_command", "nao/targets", "nao/command"),
    ("command_to_state", "nao/command", "nao/state"),
    ("capture_to_command", "capture", "nao/command"),
    ("capture_to_state", "capture", "nao/state"),
    ("capture_to_similarity", "capture", "nao/similarity"),
)


class HopLatency(NamedTuple):
    """Latency statistics of one hop [ms]; NaN when no pair was found. method: "origin" or "next"."""

    hop: str
    count: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    mean_ms: float
    method: str


class Gaps(NamedTuple):
    """Sequence accounting of one topic and publisher: messages seen, seq numbers skipped, repeats or
    steps backwards."""

    topic: str
    source: str
    messages: int
    missing: int
    out_of_order: int


def _ns(stamps: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(stamps) * 1e9).astype(np.int64)


def first_by_origin(h: Headers) -> dict[int, float]:
    """origin [ns] -> the earliest stamp [s] of a message descending from it."""
    out: dict[int, float] = {}
    for o, s in zip(_ns(h.origin_s).tolist(), h.stamp_s.tolist()):
        if o not in out or s < out[o]:
            out[o] = s
    return out


def stats(name: str, latencies_s: np.ndarray, method: str) -> HopLatency:
    lat = np.asarray(latencies_s, dtype=float) * 1e3
    if lat.size == 0:
        return HopLatency(name, 0, np.nan, np.nan, np.nan, np.nan, method)
    return HopLatency(
        name, int(lat.size), float(np.percentile(lat, 50)), float(np.percentile(lat, 99)), float(lat.max()),
        float(lat.mean()), method,
    )


def hop_latency(name: str, up: Headers | None, down: Headers, capture: Headers | None = None) -> HopLatency:
    """One hop: ``up`` None means the capture frames themselves (latency from the origin stamp).

    ``capture`` (the skeleton frames' headers) restricts a capture hop to origins that are capture
    frames: a message that descends from nothing carries its own stamp as origin and is no answer
    to a frame (zero latency otherwise).
    """
    if len(down) == 0:
        return stats(name, np.zeros(0), "origin")
    first_down = first_by_origin(down)
    if up is None:
        if capture is not None:
            frames = set(_ns(capture.origin_s).tolist())
            first_down = {o: s for o, s in first_down.items() if o in frames}
        origins = np.array(list(first_down), dtype=np.int64)
        return stats(name, np.array(list(first_down.values())) - origins / 1e9, "origin")
    first_up = first_by_origin(up)
    common = [o for o in first_down if o in first_up]
    if common:
        return stats(name, np.array([first_down[o] - first_up[o] for o in common]), "origin")
    down_stamps = np.sort(down.stamp_s)
    k = np.searchsorted(down_stamps, up.stamp_s, side="left")
    ok = k < len(down_stamps)
    return stats(name, down_stamps[k[ok]] - up.stamp_s[ok], "next")


def run_latency(run: RunLog) -> list[HopLatency]:
    """Every hop of HOPS for a run (capture stamps taken from the skeleton frames' origins)."""
    out = []
    for name, up, down in HOPS:
        capture = run["capture/skeleton"].headers if len(run["capture/skeleton"]) else None
        out.append(hop_latency(name, None if up == "capture" else run[up].headers, run[down].headers, capture))
    return out


def sequence_gaps(topic: str, h: Headers) -> list[Gaps]:
    """Gaps per publisher of one topic: seq numbers between its first and last that never arrived, and
    messages that arrived (in log order) with a seq not above the one before (late or repeated)."""
    out = []
    for source in sorted(set(h.source.tolist())):
        seq = h.seq[h.source == source]
        missing = int(seq.max() - seq.min() + 1 - np.unique(seq).size)
        out.append(Gaps(topic, source, int(seq.size), missing, int(np.sum(np.diff(seq) <= 0))))
    return out


def run_gaps(run: RunLog) -> list[Gaps]:
    """Gaps of every topic of the run that has messages."""
    return [g for topic, track in run.tracks.items() if len(track) for g in sequence_gaps(topic, track.headers)]
