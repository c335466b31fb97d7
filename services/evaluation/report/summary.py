"""The run's headline figures (summary.json) and the markdown comparison of two runs (QP on vs bypassed)."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from services.evaluation.joint_errors import JointError
from services.evaluation.report.align import Timeline
from services.evaluation.report.latency import Gaps, HopLatency
from services.evaluation.report.load import RunLog
from services.evaluation.report.margin import Fall
from services.evaluation.report.tables import FrameSimilarity

PHASES = ("D", "S", "W")
_SUPPORT = {(True, True): "double", (True, False): "left", (False, True): "right"}


def _num(x) -> float | None:
    """JSON-safe float: None for NaN."""
    x = float(x)
    return None if not math.isfinite(x) else x


def _stat(values: np.ndarray, fn) -> float | None:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return _num(fn(v)) if v.size else None


def similarity_by_phase(tl: Timeline, sim: FrameSimilarity) -> dict:
    """WBF/LLF mean and min per phase D/S/W and over all frames, with the frame counts used."""
    out = {"source": sim.source}
    for name, mask in [(p, tl.phase == p) for p in PHASES] + [("all", np.ones(len(tl), dtype=bool))]:
        ok = mask & np.isfinite(sim.wbf)
        out[name] = {
            "frames": int(ok.sum()), "wbf_mean": _stat(sim.wbf[ok], np.mean), "llf_mean": _stat(sim.llf[ok], np.mean),
            "wbf_min": _stat(sim.wbf[ok], np.min), "llf_min": _stat(sim.llf[ok], np.min),
        }
    return out


def mode_switches(run: RunLog) -> tuple[list[tuple[int, str, str]], dict[str, int]]:
    """Changes of the published mode in log order: (frame_index, from, to) and counts per "from->to"."""
    modes = run["nao/mode"]
    changes = []
    for t in range(1, len(modes)):
        if modes.mode[t] != modes.mode[t - 1]:
            changes.append((int(modes.frame_index[t]), str(modes.mode[t - 1]), str(modes.mode[t])))
    return changes, dict(Counter(f"{a}->{b}" for _, a, b in changes))


def false_switches(run: RunLog, tl: Timeline, changes, window_s: float = 1.0) -> dict:
    """Switches the person's foot contacts (capture/contacts) never back up within ±``window_s``.

    A switch into double/left/right is false when the person's support (both feet, left only, right
    only) is never that mode in the window; switches into walking are not assessed. Also the share of
    non-walking frames whose mode equals the person's support (delays of the filter count against it).
    """
    ct = run["capture/contacts"]
    if not len(ct) or not len(tl):
        return {"false_mode_switches": None, "assessed": 0, "mode_agreement": None}
    lookup = {int(f): _SUPPORT.get((bool(a), bool(b))) for f, a, b in zip(ct.frame_index, ct.left, ct.right)}
    human = np.array([lookup.get(int(f)) for f in tl.frame_index], dtype=object)
    time_of = dict(zip(tl.frame_index.tolist(), tl.time_s.tolist()))
    false, assessed = 0, 0
    for frame, _, to in changes:
        if to == "walking" or frame not in time_of:
            continue
        assessed += 1
        near = np.abs(tl.time_s - time_of[frame]) <= window_s
        false += int(not np.any(human[near] == to))
    judged = (tl.phase != "W") & np.array([h is not None for h in human])
    agree = _num(np.mean(tl.mode[judged] == human[judged])) if judged.any() else None
    return {"false_mode_switches": false, "assessed": assessed, "mode_agreement": agree}


def margin_by_phase(run: RunLog, tl: Timeline, margins: np.ndarray) -> dict:
    """CoM margin [m] min/mean per phase; each state takes the phase of the frame it answers."""
    st = run["nao/state"]
    out = {}
    phase = np.full(len(st), "D", dtype=object)
    if len(st) and len(tl):
        k = np.searchsorted(tl.origin_s, st.headers.origin_s, side="right") - 1
        phase = np.where(k >= 0, tl.phase[np.maximum(k, 0)], "D")
    for name, mask in [(p, phase == p) for p in PHASES] + [("all", np.ones(len(st), dtype=bool))]:
        m = margins[mask] if len(margins) else np.zeros(0)
        out[name] = {"min_m": _stat(m, np.min), "mean_m": _stat(m, np.mean), "states": int(np.isfinite(m).sum())}
    return out


def build_summary(run: RunLog, tl: Timeline, sim: FrameSimilarity, sim_targets: FrameSimilarity, margins: np.ndarray,
                  fall_rows: list[Fall], latency: list[HopLatency], gaps: list[Gaps], errors: list[JointError],
                  sim_speeds: FrameSimilarity | None = None) -> dict:
    """summary.json's content (see the package docstring for the keys)."""
    changes, kinds = mode_switches(run)
    by_phase = similarity_by_phase(tl, sim)
    maxima = [r.max_rad for r in errors if math.isfinite(r.max_rad)]
    return {
        "run": run.path.name,
        "frames": len(tl),
        "duration_s": _num(tl.time_s[-1] - tl.time_s[0]) if len(tl) else 0.0,
        # the joint-error table's phases (mode-switch frames apart as "*", seed 2 Table 1); the similarity
        # means take every frame in its mode's phase and count them in similarity.<phase>.frames
        "frames_per_phase": {p: int(np.sum(tl.table_phase == p)) for p in PHASES + ("*",)},
        "falls": len(fall_rows),
        "fall_times_s": [round(f.time_s, 3) for f in fall_rows],
        "wbf_mean": {p: by_phase[p]["wbf_mean"] for p in PHASES},
        "llf_mean": {p: by_phase[p]["llf_mean"] for p in PHASES},
        "similarity": by_phase,
        "similarity_targets": similarity_by_phase(tl, sim_targets) if sim_targets.source != "none" else None,
        "similarity_at_joint_speeds": similarity_by_phase(tl, sim_speeds) if sim_speeds is not None and sim_speeds.source != "none" else None,
        "mode_switches": len(changes),
        "mode_switch_kinds": kinds,
        **false_switches(run, tl, changes),
        "com_margin": margin_by_phase(run, tl, margins),
        "latency_ms": {h.hop: {"p50": _num(h.p50_ms), "p99": _num(h.p99_ms), "max": _num(h.max_ms), "count": h.count,
                               "method": h.method} for h in latency},
        "missing_messages": {g.topic + ("" if not g.source else f" ({g.source})"): g.missing for g in gaps},
        "joint_error_max_rad": _num(max(maxima)) if maxima else None,
        "joint_error_mean_rad": _num(np.mean([r.mean_rad for r in errors if math.isfinite(r.mean_rad)])) if maxima else None,
    }


def _fmt(v, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def compare_summaries(a: dict, b: dict, labels: tuple[str, str] = ("balance QP", "QP bypassed")) -> str:
    """Markdown table of two runs' summaries side by side: falls, WBF/LLF per phase, CoM margin, switches,
    latency; the last column is b - a where both are numbers."""
    rows: list[tuple[str, object, object]] = [("falls", a.get("falls"), b.get("falls"))]
    for key, label in (("wbf_mean", "WBF mean"), ("llf_mean", "LLF mean")):
        rows += [(f"{label} {p}", a.get(key, {}).get(p), b.get(key, {}).get(p)) for p in PHASES]
    for p in PHASES + ("all",):
        ma, mb = a.get("com_margin", {}).get(p, {}), b.get("com_margin", {}).get(p, {})
        rows.append((f"CoM margin min {p} [mm]", _mm(ma.get("min_m")), _mm(mb.get("min_m"))))
        rows.append((f"CoM margin mean {p} [mm]", _mm(ma.get("mean_m")), _mm(mb.get("mean_m"))))
    rows.append(("mode switches", a.get("mode_switches"), b.get("mode_switches")))
    rows.append(("joint error max [rad]", a.get("joint_error_max_rad"), b.get("joint_error_max_rad")))
    la, lb = a.get("latency_ms", {}).get("capture_to_command", {}), b.get("latency_ms", {}).get("capture_to_command", {})
    rows.append(("capture→command p99 [ms]", la.get("p99"), lb.get("p99")))
    lines = [f"| | {labels[0]} ({a.get('run', '')}) | {labels[1]} ({b.get('run', '')}) | difference |", "|---|---|---|---|"]
    for name, va, vb in rows:
        both = isinstance(va, (int, float)) and isinstance(vb, (int, float))
        diff = _fmt(float(vb) - float(va)) if both and not isinstance(va, bool) else "–"
        lines.append(f"| {name} | {_fmt(va)} | {_fmt(vb)} | {diff} |")
    return "\n".join(lines) + "\n"


def _mm(v) -> float | None:
    return None if v is None else 1e3 * float(v)

