"""Figures for docs/pivots.md: recovered dolls over rendered synth frames, and the two estimators.

Renders short synth.figure clips (640x480, noise sigma 3, H.264), tracks them with track.parts,
runs pivot.detect and doll.build, and draws frame 0 with the recovered polygons, tree and pivots
(+) against the true pivots (o). The pendulum's canvas is extended upwards to show its pivot above
the frame. A second figure scatters the SVD method's per-instant estimates of one joint against the
global fit.

    .venv/bin/python bench/pivots_figures.py
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from doll_truth import truth_and_tracks  # noqa: E402

from nodes.doll import DollParams, build_doll, doll_exchange  # noqa: E402
from nodes.pivot_estimators import pivot_svd_role  # noqa: E402
from nodes.pivot_params import PivotParams  # noqa: E402
from nodes.pivots import detect_pivots, interior_points  # noqa: E402
from nodes.synth import SynthParams, synthesize  # noqa: E402
from nodes.track import TrackParams, track_parts  # noqa: E402


def doll_panel(ax, figure: str, frames: int, workdir: Path) -> None:
    params = SynthParams(figure=figure, frames=frames, noise_sigma=3.0)
    video, _, truth = synthesize(params, workdir / figure)
    start = {n: truth.world_polygons[n][0] for n in truth.doll.names}
    tracks = track_parts(video.frames(), start, TrackParams(), fps=video.fps)
    graph = detect_pivots(tracks, PivotParams())
    doll, pose, report = build_doll(tracks, graph, DollParams())
    frame = video.frame(0)[:, :, ::-1]
    ax.imshow(frame, extent=(0, params.width, params.height, 0))
    ex = {p["name"]: p for p in doll_exchange(doll, pose)["parts"]}
    for name, part in ex.items():
        poly = np.array(part["polygon"])
        ax.fill(poly[:, 0], poly[:, 1], fill=False, ec="yellow", lw=1)
        if part["pivot"] is not None:
            px, py = part["pivot"]
            if part["parent"] is not None:
                parent_c = np.array(ex[part["parent"]]["polygon"]).mean(0)
                ax.plot([parent_c[0], px], [parent_c[1], py], "c-", lw=0.8)
            ax.plot(px, py, "r+", ms=12, mew=2)
            tx, ty = truth.world_pivots[name][0]
            ax.plot(tx, ty, "o", mfc="none", mec="lime", ms=9, mew=1.2)
            if figure == "pendulum":
                bob = np.array(part["polygon"]).mean(0)
                ax.plot([px, bob[0]], [py, bob[1]], "c--", lw=0.8)
    top = min(0.0, min(p["pivot"][1] for p in ex.values() if p["pivot"] is not None) - 40)
    ax.set_xlim(0, params.width)
    ax.set_ylim(params.height, top)
    if top < 0:
        ax.axhline(0, color="w", lw=0.8, ls=":")
    fk = report["fk_residual_px"]
    ax.set_title(f"{figure}: root {report['root']}, FK {fk['rms']:.2f} px RMS", fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])


def estimator_panel(ax) -> None:
    truth, tracks = truth_and_tracks("lamp", frames=300, noise_px=1.0, seed=2)
    a, b = "link1", "link2"
    valid = np.ones(len(tracks), bool)
    role = pivot_svd_role(
        tracks.transforms[a],
        tracks.transforms[b],
        interior_points(tracks.reference[b]),
        valid,
        3,
        np.radians(2.0),
    )
    est = role["estimates"]
    true = truth.world_pivots[b][0]
    g = detect_pivots(tracks, PivotParams(method="global"))
    edge = next(e for e in g.edges if {e["a"], e["b"]} == {a, b})
    glob = np.array(edge["pivot_in"][a])
    ax.scatter(est[:, 0] - true[0], est[:, 1] - true[1], s=6, alpha=0.4, label="svd, per instant")
    ax.plot(*(role["pivot"] - true), "bs", ms=8, label="svd, weighted median")
    ax.plot(*(glob - true), "r^", ms=9, label="global least squares")
    ax.plot(0, 0, "ko", mfc="none", ms=10, label="truth")
    ax.set_xlim(-15, 15)
    ax.set_ylim(15, -15)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x error (px)")
    ax.set_ylabel("y error (px)")
    ax.set_title("lamp link1-link2 joint, 1 px vertex jitter, 300 frames", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")


def main() -> None:
    docs = ROOT / "docs"
    docs.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        fig, axes = plt.subplots(2, 2, figsize=(11, 9))
        for ax, name in zip(
            axes.ravel(), ["metronome", "lamp", "contraption", "pendulum"], strict=True
        ):
            doll_panel(ax, name, 45, Path(tmp))
        fig.suptitle(
            "recovered doll on frame 0: polygons (yellow), pivots (red +), truth (green o)"
        )
        fig.tight_layout()
        fig.savefig(docs / "pivots_dolls.png", dpi=80)
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(5.5, 5))
    estimator_panel(ax)
    fig.tight_layout()
    fig.savefig(docs / "pivots_estimators.png", dpi=90)
    plt.close(fig)
    print("wrote docs/pivots_dolls.png, docs/pivots_estimators.png")


if __name__ == "__main__":
    main()
