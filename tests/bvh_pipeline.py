"""The chain of pipelines/bvh-walker.yaml run as functions, for the tests that measure it."""

from __future__ import annotations

import types
from collections.abc import Callable
from pathlib import Path

from nodes.doll import DollParams, build_doll
from nodes.geometry import polygon_iou
from nodes.hinge import HingeParams, hinge_parts
from nodes.outline_motion import RefineParams, refine_outlines
from nodes.pivot_params import PivotParams
from nodes.pivots import detect_pivots
from nodes.snake import run_snake_fit
from nodes.snake_geometry import visible_fractions
from nodes.snake_params import SnakeParams
from nodes.synth import synthesize
from nodes.track import TrackParams, track_parts
from nodes.transforms import apply_transforms
from tests.test_track import bvh_walker_params, mocap_figure_params

FAR_ARM_ROW = 8  # the pipeline outlines the far arm here, where the forearm shows


def once_per_seed(tmp_path_factory, prefix: str, make: Callable[[Path, int], object]):
    """seed -> make(a fresh temp dir, seed), each seed made once (for a module fixture: the tests
    of a module share the renders and runs)."""
    done: dict[int, object] = {}

    def get(seed: int):
        if seed not in done:
            done[seed] = make(tmp_path_factory.mktemp(f"{prefix}{seed}"), seed)
        return done[seed]

    return get


def run_bvh_pipeline(shared_data: Path, tmp_path: Path, seed: int) -> types.SimpleNamespace:
    """pipelines/bvh-walker.yaml but snake.refine (the doll is built on track.hinged's tracks):
    rough outlines, the far arm's on FAR_ARM_ROW -> snake.fit -> track.parts -> pivot.detect ->
    track.hinged -> doll.build, on seed ``seed``. Returns run_chain's namespace."""
    far_arm = dict.fromkeys(("upper_arm_L", "forearm_L"), FAR_ARM_ROW)
    video, rough, truth = synthesize(
        bvh_walker_params(shared_data, seed, outline_frames=far_arm), tmp_path
    )
    return run_chain(video, rough, truth)


def run_frontal_wave(shared_data: Path, tmp_path: Path, seed: int) -> types.SimpleNamespace:
    """The bvh-walker chain on the frontal wave (the in-place byebye_normal: both arms raised and
    waved, the legs still; plane ``auto`` sees it from the front; every part outlined on frame
    0), the doll rooted
    at the torso: ``root: auto`` roots a standing figure at a planted foot, the part turning
    least (docs/pivots.md "Root"). Returns run_chain's namespace."""
    params = mocap_figure_params(shared_data, "dataset-1_byebye_normal_001.bvh", seed)
    video, rough, truth = synthesize(params, tmp_path)
    return run_chain(video, rough, truth, root="torso")


def run_chain(video, rough, truth, root: str = "auto") -> types.SimpleNamespace:
    """snake.fit -> track.parts -> pivot.detect -> track.hinged -> doll.build with their
    defaults (but ``unjoined: drop`` and ``root``) on a synth.figure clip. Returns video, truth,
    fitted (Contours), tracks, hinged, hinged_graph, hinge_report, doll, pose, doll_report."""
    quiet = types.SimpleNamespace(log=lambda *a: None, progress=lambda *a, **k: None)
    fitted = run_snake_fit(quiet, SnakeParams(), video=video, contours=rough)["polygons"]
    rows = {n: fitted.frame_of(n) for n in fitted.part_frames}
    tracks = track_parts(video.frames(), fitted.parts, TrackParams(), part_rows=rows)
    graph = detect_pivots(tracks, PivotParams())
    hinged, hinged_graph, hinge_report = hinge_parts(
        lambda a, b: video.frames(a, b), tracks, graph, HingeParams()
    )
    doll, pose, doll_report = build_doll(
        hinged, hinged_graph, DollParams(unjoined="drop", root=root)
    )
    return types.SimpleNamespace(
        video=video,
        truth=truth,
        fitted=fitted,
        tracks=tracks,
        hinged=hinged,
        hinged_graph=hinged_graph,
        hinge_report=hinge_report,
        doll=doll,
        pose=pose,
        doll_report=doll_report,
    )


def outline_ious(run: types.SimpleNamespace) -> tuple[dict, dict, dict]:
    """(IoU per part of snake.fit, of snake.fit + snake.refine on the run's track.hinged tracks,
    visible fraction per part), each part against the truth on its own outline's frame (the
    part's polygon minus the nearer parts' there)."""
    refined, _ = refine_outlines(run.video.frames(), run.hinged, RefineParams())
    depth = {p.name: p.depth for p in run.truth.doll.parts}
    fitted, after, shown = {}, {}, {}
    for n, polygon in run.fitted.parts.items():
        row = run.fitted.frame_of(n)
        world = {m: run.truth.world_polygons[m][row] for m in run.fitted.parts}
        shown[n] = visible_fractions(world, depth, run.video.size)[n]
        fitted[n] = polygon_iou(polygon, world[n])
        if n in refined:  # a refined outline is the first-frame polygon: carried to its row
            polygon = apply_transforms(run.hinged.transforms[n][row : row + 1], refined[n])[0]
        after[n] = polygon_iou(polygon, world[n])
    return fitted, after, shown
