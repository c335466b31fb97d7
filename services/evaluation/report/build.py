"""Turn one run log into its run folder: tables, Table 1, figures, summary.json, report.md (and a video)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from services.evaluation.report.align import timeline
from services.evaluation.report.figures import write_figures
from services.evaluation.report.latency import run_gaps, run_latency
from services.evaluation.report.load import load_run
from services.evaluation.report.summary import build_summary
from services.evaluation.report.tables import (
    error_markdown, error_table, fall_events, falls_table, frame_similarity, joint_trajectories, joints_table, margin_table,
    mode_timeline, similarity_table, speed_limited_similarity, write_csv,
)


@dataclass(frozen=True)
class ReportSettings:
    """figures: draw the PNGs; video: render video.mp4 (needs an OpenGL context, MUJOCO_GL=osmesa);
    video_frames: at most this many frames (evenly spread over the run); video_size: one panel's
    width x height [px]; max_switch_s: longest mode-switch phase [s] (see align)."""

    figures: bool = True
    video: bool = False
    video_frames: int = 150
    video_size: tuple[int, int] = (320, 240)
    max_switch_s: float = 2.0

    def __post_init__(self) -> None:
        if self.video_frames < 1:
            raise ValueError(f"video_frames must be >= 1, got {self.video_frames}")
        if self.max_switch_s <= 0:
            raise ValueError(f"max_switch_s must be > 0 [s], got {self.max_switch_s}")


@dataclass(frozen=True)
class Report:
    """What write_report made: the summary (as in summary.json) and every file, by name."""

    summary: dict
    files: dict[str, Path]


def _report_md(summary: dict, table_md: str, figures: dict[str, Path], name: str) -> str:
    s = summary
    margin = s["com_margin"]
    mm = {p: margin[p]["min_m"] for p in ("D", "S", "W", "all")}
    margins = ", ".join(f"{p} {'–' if v is None else f'{1e3 * v:.1f}'}" for p, v in mm.items())
    lines = [f"# Run {name} ({s['run']})", "", f"{s['frames']} motion loops, {s['duration_s'] or 0:.2f} s; falls: {s['falls']}; "
             f"mode switches: {s['mode_switches']} " + (f"({s['false_mode_switches']} false of {s.get('assessed')} assessed)."
                                                         if s.get("false_mode_switches") is not None else
                                                         "(none assessed: the log has no foot contacts of the person)."), "",
             f"CoM margin min [mm], the robot's CoM inside its support polygon (< 0: outside): {margins}.", "",
             "| phase | frames | WBF mean | WBF min | LLF mean | LLF min |", "|---|---|---|---|---|---|"]
    for label, sim in (("robot", s["similarity"]), ("mapping only", s.get("similarity_targets")),
                       ("mapping at the NAO's joint speeds", s.get("similarity_at_joint_speeds"))):
        for p in ("D", "S", "W", "all") if sim else ():
            r = sim[p]
            cells = [r[k] for k in ("wbf_mean", "wbf_min", "llf_mean", "llf_min")]
            lines.append(f"| {p} ({label}) | {r['frames']} | " + " | ".join("–" if c is None else f"{c:.4f}" for c in cells) + " |")
    lines += ["", "| hop | p50 [ms] | p99 [ms] | max [ms] | count |", "|---|---|---|---|---|"]
    for hop, r in s["latency_ms"].items():
        cells = [r[k] for k in ("p50", "p99", "max")]
        lines.append(f"| {hop} | " + " | ".join("–" if c is None else f"{c:.2f}" for c in cells) + f" | {r['count']} |")
    lines += ["", "## Joint errors (seed 2 Table 1)", "", table_md, "## Figures", ""]
    lines += [f"![{key}]({path.name})" for key, path in figures.items()]
    return "\n".join(lines) + "\n"


#: what `mimic imitate` adds to summary.json from the services' health at the run's end: not in the log
RUN_TIME_FIELDS = ("messages_logged", "balance_control", "balance_control_this_clip", "mapping", "replay")


def _run_time_fields(path: Path) -> dict:
    """RUN_TIME_FIELDS of an earlier summary.json at ``path``: a report rebuilt in the run's folder keeps
    them (a rebuild elsewhere, or of a log recorded by `mimic record`, has none to keep)."""
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return {k: old[k] for k in RUN_TIME_FIELDS if isinstance(old, dict) and k in old}


def write_report(log_path: str | Path, out: str | Path, settings: ReportSettings | None = None) -> Report:
    """Read ``log_path`` (a run's MCAP) and write the run folder ``out`` (created if needed).

    Files: summary.json, report.md, similarity.csv, similarity_targets.csv and
    similarity_joint_speeds.csv (when the log has targets: the mapping alone, and as the NAO's
    joint speeds let it be followed), joints.csv, modes.csv, com_margin.csv, falls.csv, latency.csv, gaps.csv,
    joint_errors.csv, joint_errors.md, the figures (figures.FIGURES) and, if asked, video.mp4.

    A summary.json already in ``out`` (the run's own) lends its RUN_TIME_FIELDS to the new one.

    Raises:
        RecordingError: the log cannot be read or holds no run topic.
    """
    settings = settings or ReportSettings()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    run = load_run(log_path)
    tl = timeline(run, settings.max_switch_s)
    sim, sim_t = frame_similarity(run, tl, "state"), frame_similarity(run, tl, "targets")
    sim_v = speed_limited_similarity(run, tl)
    human, robot = joint_trajectories(run, tl)
    margins = margin_table(run)
    fall_rows = fall_events(run, tl)
    latency, gaps = run_latency(run), run_gaps(run)
    errors = error_table(tl, human, robot)
    files = {
        "similarity.csv": write_csv(out / "similarity.csv", similarity_table(tl, sim)),
        "joints.csv": write_csv(out / "joints.csv", joints_table(tl, human, robot)),
        "modes.csv": write_csv(out / "modes.csv", mode_timeline(tl, run)),
        "com_margin.csv": write_csv(out / "com_margin.csv", margins),
        "falls.csv": write_csv(out / "falls.csv", falls_table(fall_rows)),
        "latency.csv": write_csv(out / "latency.csv", {k: np.array([getattr(h, k) for h in latency], dtype=object)
                                                       for k in latency[0]._fields}),
        "gaps.csv": write_csv(out / "gaps.csv", {k: np.array([getattr(g, k) for g in gaps], dtype=object)
                                                 for k in ("topic", "source", "messages", "missing", "out_of_order")}),
        "joint_errors.csv": write_csv(out / "joint_errors.csv", {k: np.array([getattr(r, k) for r in errors], dtype=object)
                                                                 for k in ("joint", "mean_rad", "max_rad", "phase")}),
    }
    if sim_t.source != "none":
        files["similarity_targets.csv"] = write_csv(out / "similarity_targets.csv", similarity_table(tl, sim_t))
    if sim_v.source != "none":
        files["similarity_joint_speeds.csv"] = write_csv(out / "similarity_joint_speeds.csv", similarity_table(tl, sim_v))
    table_md = error_markdown(errors)
    (out / "joint_errors.md").write_text(table_md)
    files["joint_errors.md"] = out / "joint_errors.md"
    summary = build_summary(run, tl, sim, sim_t, margins.get("margin_m", np.zeros(0)), fall_rows, latency, gaps, errors, sim_v)
    figures = write_figures(out, tl, human, robot, sim, margins, sim_v) if settings.figures and len(tl) else {}
    files |= {p.name: p for p in figures.values()}
    if settings.video:
        from services.evaluation.report.video import write_video  # noqa: PLC0415 - needs an OpenGL context

        files["video.mp4"] = write_video(run, out / "video.mp4", max_frames=settings.video_frames, size=settings.video_size)
    elif (out / "video.mp4").is_file():  # rebuilt in its run folder without rendering: the run's video is still there
        files["video.mp4"] = out / "video.mp4"
    summary["files"] = sorted(files) + ["summary.json", "report.md"]
    summary.update(_run_time_fields(out / "summary.json"))
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "report.md").write_text(_report_md(summary, table_md, figures, out.resolve().name))
    files["summary.json"], files["report.md"] = out / "summary.json", out / "report.md"
    return Report(summary, files)

