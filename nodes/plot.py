"""plot.pose: PNG plots of chosen pose columns, before and after, with the events marked.

One panel per column (x: frames, trajectory rows; y: the column's units, degrees for angles): the
input in grey, ``after`` in colour; from ``events``: anticipation working intervals shaded with
their five landmarks (L1..L5) and tau, turning points as triangles, off-floor phases of each foot as
bars along the bottom. matplotlib (Agg backend) is imported only when the node runs.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node
from nodes.file_kinds import PngFile
from nodes.png import write_png


class PlotParams(BaseModel):
    columns: list[str] = Field(
        default_factory=list,
        description="pose columns to plot; empty = every angle column (at most max_panels)",
        json_schema_extra={"unit": "column names"},
    )
    max_panels: int = Field(
        8, ge=1, le=64, description="at most this many panels", json_schema_extra={"unit": "panels"}
    )
    title: str = Field("", description="figure title", json_schema_extra={"unit": ""})
    width_px: int = Field(
        1400, ge=200, le=8000, description="image width", json_schema_extra={"unit": "px"}
    )
    panel_height_px: int = Field(
        260, ge=80, le=2000, description="height of one panel", json_schema_extra={"unit": "px"}
    )
    degrees: bool = Field(
        True, description="show angle columns in degrees", json_schema_extra={"unit": ""}
    )
    path: PngFile = Field(
        "",
        description="also write the PNG here (empty = only the Image output)",
        json_schema_extra={"unit": ""},
    )


def _scale(column: str, degrees: bool) -> tuple[float, str]:
    if column.endswith(".theta") and degrees:
        return 180.0 / np.pi, "deg"
    return 1.0, "rad" if column.endswith(".theta") else "px"


def render_pose_plot(
    before, after=None, events=None, params: PlotParams | None = None, labels=("input", "output")
) -> np.ndarray:
    """BGR uint8 image of the plot (see module doc). ``after`` is one PoseTrajectory or a list of
    (label, PoseTrajectory) to compare several outputs; ``labels[0]`` names the input."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = params or PlotParams()
    columns = (p.columns or before.angle_columns())[: p.max_panels]
    for c in columns:
        if c not in before.columns:
            raise NodeError(f"plot.pose: parameter 'columns': no pose column {c!r}")
    items = events.items if events is not None else []
    feet = sorted({e["foot"] for e in items if e.get("kind") == "phase"})
    dpi = 100
    fig, axes = plt.subplots(
        len(columns),
        1,
        figsize=(p.width_px / dpi, p.panel_height_px * len(columns) / dpi),
        dpi=dpi,
        sharex=True,
        squeeze=False,
    )
    frames = np.arange(len(before))
    for ax, col in zip(axes[:, 0], columns, strict=True):
        k, unit = _scale(col, p.degrees)
        y0 = before.column(col) * k
        ax.plot(frames, y0, color="0.55", lw=1.6, label=labels[0])
        afters = after if isinstance(after, list) else [] if after is None else [(labels[1], after)]
        for i, (label, out) in enumerate(afters):
            if col in out.columns:
                color = ("tab:red", "tab:blue", "tab:green", "tab:orange")[i % 4]
                ax.plot(np.arange(len(out)), out.column(col) * k, color=color, lw=1.3, label=label)
        for e in items:
            if e.get("column") != col:
                continue
            if e["kind"] == "window" and "skipped" not in e:
                ax.axvspan(e["tau"], e["working_end"], color="tab:orange", alpha=0.12, lw=0)
                lm = np.asarray(e["landmarks"], float)
                ax.plot(lm[:, 0], lm[:, 1] * k, "o", ms=4, mfc="none", mec="tab:blue")
                ax.axvline(e["tau"], color="tab:blue", lw=0.6, ls=":")
                ax.text(
                    e["tau"],
                    lm[0, 1] * k,
                    f" c{e['case']}",
                    fontsize=7,
                    color="tab:blue",
                    va="bottom",
                )
            elif e["kind"] == "turning_points":
                mx, mn = np.asarray(e["maxima"], int), np.asarray(e["minima"], int)
                ax.plot(mx, y0[mx], "^", ms=5, color="tab:green", label="maxima")
                ax.plot(mn, y0[mn], "v", ms=5, color="tab:purple", label="minima")
        if feet:
            lo, hi = ax.get_ylim()
            band = (hi - lo) * 0.04
            for i, foot in enumerate(feet):
                y = lo + band * (i + 0.5)
                for e in items:
                    if e.get("kind") == "phase" and e["foot"] == foot and e["state"] == "off":
                        ax.plot(
                            [e["start"], e["end"] - 1],
                            [y, y],
                            lw=3,
                            color=f"C{i + 4}",
                            solid_capstyle="butt",
                            label=f"{foot} off floor",
                        )
        ax.set_ylabel(f"{col} ({unit})", fontsize=8)
        ax.grid(alpha=0.25)
        handles, names = ax.get_legend_handles_labels()
        unique = dict(zip(names, handles, strict=True))
        ax.legend(
            unique.values(),
            unique.keys(),
            fontsize=7,
            loc="lower right",
            ncol=6,
            bbox_to_anchor=(1.0, 1.0),
            frameon=False,
            borderaxespad=0.1,
        )
    axes[-1, 0].set_xlabel(f"frame (fps {before.fps:g})")
    if p.title:
        fig.suptitle(p.title, fontsize=10)
    fig.tight_layout()
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    plt.close(fig)
    return np.ascontiguousarray(rgba[:, :, [2, 1, 0]])


@node(
    "plot.pose",
    version=1,
    params=PlotParams,
    inputs={"pose": "PoseTrajectory", "after": "PoseTrajectory", "events": "Events"},
    outputs={"image": "Image"},
    optional_inputs=("after", "events"),
)
def run_plot_pose(ctx, params: PlotParams, pose, after=None, events=None):
    """Before/after curves of pose columns with windows, landmarks, turning points and phases."""

    from nodes.types import Image

    pixels = render_pose_plot(pose, after, events, params)
    if params.path:
        write_png(params.path, pixels, "plot.pose")
    return {"image": Image(pixels)}
