"""The pipeline of the method as one schematic, each part marked with the notebook that teaches it.

    from mva_tutorial.viz.pipeline import plot_pipeline
    plot_pipeline(highlight=3)        # notebook 03's part marked "you are here"

Only matplotlib: it needs no dataset, no model and no renderer, so every notebook can open
with it. ``python -m mva_tutorial.viz.pipeline docs/pipeline.png`` writes the README's copy.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import matplotlib.pyplot as plt
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

__all__ = ["ARROWS", "BANDS", "HIGHLIGHT", "Stage", "STAGES"]

HIGHLIGHT = "#e8590c"
FILL, FILL_ON, EDGE, TEXT_MUTED = "#e7f0fa", "#fff1e6", "#4a6fa5", "#555555"


@dataclass(frozen=True)
class Stage:
    """One box of the schematic: its centre, size, text and the notebook that teaches it."""

    key: str
    x: float
    y: float
    w: float
    h: float
    title: str
    detail: str
    notebook: int


# The boxes, left to right, in data coordinates of a 16.7 x 6 canvas (paper sections in detail).
STAGES = (
    Stage("images", 1.05, 3.6, 1.9, 1.6, "K input views", "RGB + mask,\nno camera\nposes", 2),
    Stage("f_theta", 3.6, 3.6, 2.6, 1.6, r"$f_\theta$ (2D UNet)",
          "per pixel: coordinates $\\hat{x}^g$,\nsymmetry probabilities $P^g$,\n"
          "features ($L_c$, $L_s$; §3.1)", 1),
    Stage("splat", 6.35, 3.6, 2.3, 1.6, "lift + splat", "features into the voxel\n"
          "grid at the predicted\ncoordinates (eqs. 3-4)", 3),
    Stage("average", 8.95, 3.6, 2.3, 1.6, "average views", "one grid for K views,\n"
          "in any order\n(eq. 5, §3.2)", 4),
    Stage("unet", 11.5, 3.6, 2.2, 1.6, r"3D UNet $h_\psi$",
          "refines the\naveraged grid\n(§3.3)", 5),
    Stage("occupancy", 14.9, 4.75, 2.8, 1.25, "occupancy", "voxel probabilities,\n"
          "meshes, IoU", 6),
    Stage("render", 14.9, 2.45, 2.8, 1.25, "renderer", "novel views: rays through\n"
          "the grid, occlusion weights", 7),
    Stage("evaluate", 8.45, 0.65, 16.3, 0.95, "baselines and evaluation",
          "IoU and L1 against Depth and Pose and 3D-R2N2, with 1 to 5 views", 8),
    Stage("train", 6.75, 5.55, 12.9, 0.85, "training the whole model",
          r"$L_c + L_s + L_{vol} + L_{vs}$ at once, the coordinates detached before the splat",
          9),
)
BANDS = ("evaluate", "train")  # drawn as wide bands with a one-line title, not as boxes
ARROWS = (("images", "f_theta"), ("f_theta", "splat"), ("splat", "average"),
          ("average", "unet"), ("unet", "occupancy"), ("unet", "render"))


def _stage(key: str) -> Stage:
    return next(s for s in STAGES if s.key == key)


def plot_pipeline(highlight: int | None = None, ax=None, title: bool = True):
    """Draw the schematic; ``highlight`` (a notebook number 1-9) marks its part "you are here".

    Returns the figure. Each box carries the notebook number that teaches it ("nb 03").
    """
    numbers = {s.notebook for s in STAGES}
    if highlight is not None and int(highlight) not in numbers:
        raise ValueError(f"highlight={highlight!r}: the notebooks are {sorted(numbers)}")
    if ax is None:
        fig, ax = plt.subplots(figsize=(13.5, 5.1))
    else:
        fig = ax.figure
    ax.set_xlim(0, 16.7)
    ax.set_ylim(0.1, 6.1)
    ax.set_axis_off()
    for s in STAGES:
        on = highlight is not None and s.notebook == int(highlight)
        ax.add_patch(FancyBboxPatch(
            (s.x - s.w / 2, s.y - s.h / 2), s.w, s.h, boxstyle="round,pad=0.02,rounding_size=0.12",
            facecolor=FILL_ON if on else FILL, edgecolor=HIGHLIGHT if on else EDGE,
            linewidth=3.0 if on else 1.2, zorder=2))
        badge = f"notebook {s.notebook:02d}"
        colour = HIGHLIGHT if on else EDGE
        if s.key in BANDS:
            ax.text(s.x, s.y + 0.17, f"{badge}: {s.title}", ha="center", va="center",
                    fontsize=10, fontweight="bold", color="black", zorder=3)
            ax.text(s.x, s.y - 0.2, s.detail, ha="center", va="center", fontsize=8.5,
                    color=TEXT_MUTED, zorder=3)
            if on:
                ax.text(s.x + s.w / 2 - 0.15, s.y + 0.17, "you are here", ha="right",
                        va="center", fontsize=10, color=HIGHLIGHT, fontweight="bold", zorder=3)
            continue
        ax.text(s.x, s.y + s.h / 2 - 0.16, s.title, ha="center", va="top", fontsize=10.5,
                fontweight="bold", zorder=3)
        ax.text(s.x, s.y + s.h / 2 - 0.55, s.detail, ha="center", va="top", fontsize=8.2,
                color=TEXT_MUTED, linespacing=1.3, zorder=3)
        ax.text(s.x, s.y + s.h / 2 + 0.07, badge, ha="center", va="bottom", fontsize=8.5,
                color=colour, fontweight="bold", zorder=3)
        if on:
            ax.text(s.x, s.y - s.h / 2 - 0.08, "you are here", ha="center", va="top",
                    fontsize=10, color=HIGHLIGHT, fontweight="bold", zorder=3)
    for a, b in ARROWS:
        sa, sb = _stage(a), _stage(b)
        start = (sa.x + sa.w / 2, sa.y)
        end = (sb.x - sb.w / 2, sb.y)
        ax.add_patch(FancyArrowPatch(start, end, arrowstyle="-|>", mutation_scale=14,
                                     color=EDGE, linewidth=1.4, zorder=1,
                                     connectionstyle="arc3,rad=0.0"))
    # Both outputs feed the evaluation band.
    ev = _stage("evaluate")
    for key in ("render",):
        s = _stage(key)
        ax.add_patch(FancyArrowPatch((s.x, s.y - s.h / 2 - 0.05), (s.x, ev.y + ev.h / 2),
                                     arrowstyle="-|>", mutation_scale=12, color=EDGE,
                                     linewidth=1.0, linestyle="--", zorder=1))
    if title:
        ax.set_title("Object-centric multi-view aggregation: from a few images to occupancy "
                     "and novel views", fontsize=11.5)
    return fig


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = argv[0] if argv else "docs/pipeline.png"
    fig = plot_pipeline()
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
