"""The figures of seed 2 Figs. 11-15 (and the CoM margin) as PNG, drawn with matplotlib's Agg backend.

Fig. 11 / 12: left / right key joint angle trajectories, human skeleton model (the mapper's targets)
vs robot, panels (a)-(f) = ShoulderPitch, ShoulderRoll, ElbowRoll, HipRoll, HipPitch, KneePitch
(Table 1's order; the seed's text cites Fig. 11(d)-(f) as the left leg). Fig. 13: WBF and LLF index
per motion loop. Fig. 14 / 15: the thigh / tibia WBF and LLF link coefficients of the leg that is
lifted in single support (the seed's left; chosen from the run as the side lifted most often).
Every x axis is the motion loop (capture frame counted from 1); the background marks the phase.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from services.evaluation.report.align import Timeline  # noqa: E402
from services.evaluation.report.tables import FrameSimilarity  # noqa: E402
from services.evaluation.similarity import LINKS  # noqa: E402
from shared.robots.nao import NAO_JOINTS  # noqa: E402

PHASE_COLOURS = {"D": None, "S": "#cfe3f7", "*": "#f9d9b5", "W": "#d5f0d0"}
PHASE_NAMES = {"D": "double support", "S": "single support", "*": "mode switch", "W": "walking"}
_KEY = ("ShoulderPitch", "ShoulderRoll", "ElbowRoll", "HipRoll", "HipPitch", "KneePitch")
FIGURES: dict[str, str] = {
    "fig11": "fig11_left_joints.png", "fig12": "fig12_right_joints.png", "fig13": "fig13_similarity.png",
    "fig14": "fig14_thigh.png", "fig15": "fig15_tibia.png", "com_margin": "com_margin.png",
}


def _loops(tl: Timeline) -> np.ndarray:
    return (tl.frame_index - tl.frame_index[0] + 1) if len(tl) else np.zeros(0)


def _shade(ax, tl: Timeline, x: np.ndarray) -> None:
    """Background spans for the non-double phases."""
    if not len(tl):
        return
    starts = np.flatnonzero(np.concatenate([[True], tl.table_phase[1:] != tl.table_phase[:-1]]))
    ends = np.concatenate([starts[1:], [len(tl)]]) - 1
    for s, e in zip(starts, ends):
        colour = PHASE_COLOURS.get(tl.table_phase[s])
        if colour:
            ax.axvspan(x[s] - 0.5, x[e] + 0.5, color=colour, lw=0, zorder=0)


def _legend_phases(fig, tl: Timeline) -> None:
    present = [p for p in ("S", "*", "W") if np.any(tl.table_phase == p)]
    handles = [plt.Rectangle((0, 0), 1, 1, color=PHASE_COLOURS[p]) for p in present]
    if handles:
        fig.legend(handles, [PHASE_NAMES[p] for p in present], loc="lower center", ncol=len(handles), fontsize=8, frameon=False)


def joints_figure(path: Path, tl: Timeline, human: np.ndarray, robot: np.ndarray, side: str, number: int) -> Path:
    """Fig. 11 (side "L") or 12 ("R"): six key joints, human model vs robot [rad]."""
    x = _loops(tl)
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for k, (ax, key) in enumerate(zip(axes.ravel(), _KEY)):
        j = NAO_JOINTS.index(side + key)
        _shade(ax, tl, x)
        ax.plot(x, human[:, j], color="tab:blue", lw=1.2, label="human model")
        ax.plot(x, robot[:, j], color="tab:red", lw=1.0, ls="--", label="robot")
        ax.set_title(f"({'abcdef'[k]}) {side}{key}", fontsize=10)
        ax.set_ylabel("angle [rad]", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("motion loop")
    axes[0, 0].legend(fontsize=8)
    which = "Left" if side == "L" else "Right"
    fig.suptitle(f"Figure {number}. {which} key joint angle trajectories of the human and the robot")
    _legend_phases(fig, tl)
    fig.subplots_adjust(left=0.06, right=0.99, top=0.9, bottom=0.12, wspace=0.28, hspace=0.3)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def similarity_figure(path: Path, tl: Timeline, wbf: np.ndarray, llf: np.ndarray, title: str,
                      ceiling: tuple[np.ndarray, np.ndarray] | None = None) -> Path:
    """Fig. 13-15 style: a WBF and an LLF trajectory over the motion loops; ``ceiling`` (WBF, LLF of the
    mapping at the NAO's joint speeds) dashed beside them."""
    x = _loops(tl)
    fig, ax = plt.subplots(figsize=(9, 3.8))
    _shade(ax, tl, x)
    ax.plot(x, wbf, color="tab:blue", lw=1.2, label="WBF")
    ax.plot(x, llf, color="tab:red", lw=1.2, label="LLF")
    series = [wbf, llf]
    if ceiling is not None:
        ax.plot(x, ceiling[0], color="tab:blue", lw=0.9, ls="--", alpha=0.7, label="WBF, mapping at the NAO's joint speeds")
        ax.plot(x, ceiling[1], color="tab:red", lw=0.9, ls="--", alpha=0.7, label="LLF, mapping at the NAO's joint speeds")
        series += list(ceiling)
    finite = np.concatenate([v[np.isfinite(v)] for v in series])
    lo = float(finite.min()) if finite.size else 0.0
    ax.set_ylim(max(-1.0, min(0.9, lo - 0.02)), 1.005)
    ax.set_xlabel("motion loop")
    ax.set_ylabel("similarity index")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    _legend_phases(fig, tl)
    fig.subplots_adjust(left=0.08, right=0.99, top=0.91, bottom=0.2)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def margin_figure(path: Path, time_s: np.ndarray, margin_m: np.ndarray, fallen: np.ndarray) -> Path:
    """CoM margin over time [mm], zero line = the support polygon's edge, falls marked."""
    fig, ax = plt.subplots(figsize=(9, 3.2))
    ax.plot(time_s, 1e3 * margin_m, color="tab:green", lw=1.0)
    ax.axhline(0.0, color="k", lw=0.8)
    if np.any(fallen):
        ax.fill_between(time_s, 0, 1, where=fallen, color="tab:red", alpha=0.2, transform=ax.get_xaxis_transform(), label="fallen")
        ax.legend(fontsize=8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("CoM margin [mm]")
    ax.set_title("CoM ground projection: signed distance to the support polygon edge (+ inside)", fontsize=10)
    ax.grid(alpha=0.3)
    fig.subplots_adjust(left=0.08, right=0.99, top=0.9, bottom=0.16)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def lifted_side(tl: Timeline) -> str:
    """"left" or "right": the leg lifted in more single-support frames (standing on the right lifts the left)."""
    return "right" if np.sum(tl.mode == "left") > np.sum(tl.mode == "right") else "left"


def write_figures(out: Path, tl: Timeline, human: np.ndarray, robot: np.ndarray, sim: FrameSimilarity,
                  margin_cols: dict[str, np.ndarray], ceiling: FrameSimilarity | None = None) -> dict[str, Path]:
    """All figures into ``out``; returns {figure key: path} (keys of FIGURES). ``ceiling``: the mapping
    at the NAO's joint speeds, drawn dashed in Fig. 13."""
    out = Path(out)
    side = lifted_side(tl)
    thigh, tibia = LINKS.index(f"thigh_{side}"), LINKS.index(f"tibia_{side}")
    paths = {
        "fig11": joints_figure(out / FIGURES["fig11"], tl, human, robot, "L", 11),
        "fig12": joints_figure(out / FIGURES["fig12"], tl, human, robot, "R", 12),
        "fig13": similarity_figure(out / FIGURES["fig13"], tl, sim.wbf, sim.llf,
                                   "Figure 13. Similarity index trajectories (WBF, LLF)",
                                   (ceiling.wbf, ceiling.llf) if ceiling is not None and ceiling.source != "none" else None),
        "fig14": similarity_figure(out / FIGURES["fig14"], tl, sim.wbf_links[:, thigh], sim.llf_links[:, thigh],
                                   f"Figure 14. {side.capitalize()}-thigh similarity index trajectories"),
        "fig15": similarity_figure(out / FIGURES["fig15"], tl, sim.wbf_links[:, tibia], sim.llf_links[:, tibia],
                                   f"Figure 15. {side.capitalize()}-tibia similarity index trajectories"),
    }
    if len(margin_cols.get("margin_m", ())):
        paths["com_margin"] = margin_figure(out / FIGURES["com_margin"], margin_cols["time_s"], margin_cols["margin_m"],
                                            margin_cols["fallen"].astype(bool))
    return paths
