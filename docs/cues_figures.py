"""Figures and numbers of docs/cues.md: cue.anticipation next to cue.cartoon_filter (the peer
method) on the same signals, the stability sieve, gait phases and motion caricature.

Run: .venv/bin/python docs/cues_figures.py  (writes docs/cues-*.png and bench/results/cues.json;
the mocap parts are skipped when /work/shared/data is absent).
"""

from __future__ import annotations

import json
import sys
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nodes.anticipation import AnticipationParams, anticipate, window_record  # noqa: E402
from nodes.caricature import ExaggerateParams, run_exaggerate  # noqa: E402
from nodes.cartoon import automatic_sigma, cartoon_filter  # noqa: E402
from nodes.gait import GaitParams, gait_phases  # noqa: E402
from nodes.kinematics import PoseTrajectory, forward_kinematics  # noqa: E402
from nodes.plot import PlotParams, render_pose_plot  # noqa: E402
from nodes.signal import stability_sieve  # noqa: E402
from nodes.synth import SynthParams, figure_truth  # noqa: E402
from nodes.types import Events  # noqa: E402

MOCAP = Path("/work/shared/data/mocap_bandai/dataset-1_walk_normal_001.bvh")
DOCS = ROOT / "docs"
SNAPPY = AnticipationParams(
    pause=0.05, skew=0.45, release=0.7, emphasis=0.006, min_working_frames=10
)


def write_png(path: Path, pixels: np.ndarray) -> None:
    import cv2

    cv2.imwrite(str(path), pixels)
    print("wrote", path.relative_to(ROOT))


def excursion(x: np.ndarray, y: np.ndarray) -> dict:
    """How far y goes beyond x's own range (deg for angles): above its max, below its min."""
    return {
        "beyond_max": float(np.degrees(max(0.0, y.max() - x.max()))),
        "beyond_min": float(np.degrees(max(0.0, x.min() - y.min()))),
        "rms_change": float(np.degrees(np.sqrt(np.mean((y - x) ** 2)))),
        "max_first_difference_ratio": float(
            np.max(np.abs(np.diff(y))) / max(np.max(np.abs(np.diff(x))), 1e-12)
        ),
    }


def velocity_step_numbers(fps: float = 30.0) -> dict:
    """Rest -> 0.6 rad/s -> rest: anticipation depth before the start, overshoot after the stop."""
    n, t0, t1, v = 120, 40, 80, 0.02
    x = v * np.clip(np.arange(n) - t0, 0, t1 - t0)
    results = {}
    sigma = automatic_sigma(x)
    outputs = {
        f"cue.cartoon_filter (amplitude 1, auto width {sigma:.1f} frames)": cartoon_filter(
            x, sigma, 1.0
        ),
        "cue.cartoon_filter (amplitude 1, width 3 frames = 0.1 s)": cartoon_filter(x, 3.0, 1.0),
        "cue.anticipation (snappy, threshold 1 rad/s^2)": anticipate(
            x, fps, SNAPPY.model_copy(update={"accel_threshold": 1.0})
        )[0],
    }
    for name, y in outputs.items():
        results[name] = {
            "anticipation_deg": float(np.degrees(max(0.0, -y[: t0 + 3].min()))),
            "overshoot_deg": float(np.degrees(max(0.0, y[t1 - 3 :].max() - x[-1]))),
            "lag_before_stop_deg": float(np.degrees(max(0.0, x[t1 - 3] - y[t1 - 3]))),
        }
    return {"signal": "rest -> 0.6 rad/s at frame 40 -> rest at frame 80 (30 fps)", **results}


def compare(before: PoseTrajectory, column: str, title: str, png: Path, params=SNAPPY) -> dict:
    """Both methods on one column; plot and numbers."""
    x = before.column(column)
    j = before.columns.index(column)
    y_ant, windows = anticipate(x, before.fps, params)
    sigma = automatic_sigma(x)
    y_cart = cartoon_filter(x, sigma, 1.0)
    vals_a, vals_c = before.values.copy(), before.values.copy()
    vals_a[:, j], vals_c[:, j] = y_ant, y_cart
    events = Events([window_record(column, w) for w in windows])
    img = render_pose_plot(
        before,
        [
            ("cue.anticipation (snappy)", before.with_values(vals_a)),
            (f"cue.cartoon_filter (sigma {sigma:.1f} frames)", before.with_values(vals_c)),
        ],
        events,
        PlotParams(columns=[column], title=title, panel_height_px=330),
    )
    write_png(png, img)
    active = [w for w in windows if not w.skipped]
    return {
        "column": column,
        "windows": len(active),
        "cases": sorted({w.case for w in active}),
        "cue.anticipation": excursion(x, y_ant),
        "cue.cartoon_filter": {**excursion(x, y_cart), "sigma_frames": sigma},
    }


def sieve_figure() -> dict:
    rng = np.random.default_rng(7)
    period, n = 11.0, 70
    t = np.arange(n)
    clean = np.sin(2 * np.pi * t / period + 0.4)
    z = clean + rng.normal(0, 1 / np.sqrt(20), n)
    tp = stability_sieve(z)
    pose = PoseTrajectory(
        ["root.x", "root.y", "signal.theta"], np.column_stack([0 * t, 0 * t, z]), 30.0
    )
    clean_pose = pose.with_values(np.column_stack([0 * t, 0 * t, clean]))
    events = Events(
        [
            {
                "kind": "turning_points",
                "column": "signal.theta",
                "tau0": tp.tau0,
                "maxima": tp.maxima.tolist(),
                "minima": tp.minima.tolist(),
            }
        ]
    )
    img = render_pose_plot(
        pose,
        [("clean signal", clean_pose)],
        events,
        PlotParams(
            columns=["signal.theta"],
            degrees=False,
            panel_height_px=320,
            title=f"stability sieve on a noisy sinusoid (10 dB, period {period:g} frames): "
            f"tau0 = {tp.tau0:g}, stable class {tp.interval}",
        ),
        labels=("noisy input", ""),
    )
    write_png(DOCS / "cues-sieve.png", img)
    return {"period": period, "tau0": tp.tau0, "interval": list(tp.interval)}


def doll_sheet(doll, poses: list[tuple[str, PoseTrajectory]], frames: list[int], floor_y, png):
    """Rows of FK doll drawings (image coordinates, y down) at the frames, one row per pose."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        len(poses),
        len(frames),
        figsize=(1.9 * len(frames), 3.2 * len(poses)),
        sharey=True,
        squeeze=False,
    )
    base = forward_kinematics(doll, poses[0][1])
    for row, (label, pose) in enumerate(poses):
        fk = forward_kinematics(doll, pose)
        for ax, f in zip(axes[row], frames, strict=True):
            for part in sorted(doll.parts, key=lambda q: -q.depth):  # far first
                poly = fk[part.name][f]
                ax.fill(
                    poly[:, 0],
                    poly[:, 1],
                    alpha=0.75,
                    lw=0.5,
                    ec="k",
                    color=f"C{doll.names.index(part.name) % 10}",
                )
            ax.axhline(floor_y, color="k", lw=0.6)
            cx = base[doll.root.name][f][:, 0].mean()
            ax.set_xlim(cx - 150, cx + 150)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_title(f"{label}, frame {f}", fontsize=7)
    axes[0, 0].invert_yaxis()
    fig.tight_layout()
    fig.savefig(png, dpi=80)
    plt.close(fig)
    print("wrote", png.relative_to(ROOT))


def caricature_figure(doll, pose, columns, title, png, sheet=None) -> dict:
    states, records, info = gait_phases(doll, pose, GaitParams())
    events = Events(records)
    monty_python = ExaggerateParams(
        exaggeration=2.2, detail_gain=1.2, hold_ramp_frames=3, plant="root"
    )  # the preset
    ctx = types.SimpleNamespace(node_id="x", progress=lambda *a, **k: None, log=lambda m: None)
    out = run_exaggerate(ctx, monty_python, pose, events, doll)["pose"]
    img = render_pose_plot(pose, out, events, PlotParams(columns=columns, title=title))
    write_png(png, img)
    if sheet is not None:
        doll_sheet(
            doll,
            [("input", pose), ("monty-python", out)],
            list(range(60, 100, 4)),
            info["floor_y"],
            sheet,
        )
    fk0, fk1 = forward_kinematics(doll, pose), forward_kinematics(doll, out)
    planted = max(
        float(np.linalg.norm(fk1[f] - fk0[f], axis=2).max(1)[on].max()) for f, on in states.items()
    )
    swing = max(
        float(np.linalg.norm(fk1[f] - fk0[f], axis=2).max(1)[~on].max()) for f, on in states.items()
    )
    n_dis = sum(r["kind"] == "disagreement" for r in records)
    return {
        "planted_foot_max_move_px": planted,
        "swing_foot_max_change_px": swing,
        "quadrature_fk_disagreements": n_dis,
        "kinds": info["kinds"],
    }


def main() -> None:
    results: dict = {"velocity_step": velocity_step_numbers()}
    metronome = figure_truth(SynthParams(figure="metronome", frames=120, width=320, height=240))
    results["metronome"] = compare(
        metronome.pose,
        "beater.theta",
        "metronome truth: cue.anticipation (snappy) vs cue.cartoon_filter",
        DOCS / "cues-metronome.png",
    )
    results["sieve"] = sieve_figure()
    walker = figure_truth(SynthParams(figure="walker", frames=120, width=320, height=240))
    results["walker_caricature"] = caricature_figure(
        walker.doll,
        walker.pose,
        ["thigh_near.theta", "shin_near.theta", "foot_near.theta", "upper_arm.theta"],
        "synthetic walker: cue.exaggerate (monty-python), feet held while on the floor",
        DOCS / "cues-caricature-walker.png",
    )
    if MOCAP.is_file():
        from nodes.poseio import PoseLoadParams, load_pose_file

        doll, pose, _ = load_pose_file(PoseLoadParams(path=str(MOCAP)))
        results["mocap_walk"] = compare(
            pose,
            "thigh_L.theta",
            "mocap walk (Bandai Namco, CC BY-NC 4.0), left thigh: cue.anticipation (snappy) vs "
            "cue.cartoon_filter",
            DOCS / "cues-walk.png",
        )
        results["mocap_caricature"] = caricature_figure(
            doll,
            pose,
            ["thigh_L.theta", "shin_L.theta", "foot_L.theta", "upper_arm_L.theta"],
            "mocap walk: cue.exaggerate (monty-python), feet held while on the floor",
            DOCS / "cues-caricature-mocap.png",
            sheet=DOCS / "cues-caricature-mocap-sheet.png",
        )
    else:
        print(f"skipping the mocap figures: {MOCAP} is not available")
    out = ROOT / "bench" / "results" / "cues.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
    print(json.dumps(results, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
