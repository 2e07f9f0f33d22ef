"""BVH motion capture: parse, forward kinematics, write a 2D doll as BVH, and project a 3D skeleton
onto a plane to make a 2D doll and pose trajectory.

Pure functions, no engine. BVH conventions: Y up, angles in degrees, a joint's rotation channels
compose in the order listed (``Zrotation Xrotation Yrotation`` -> R = Rz Rx Ry), position channels
replace the joint's OFFSET (as in the Bandai Namco captures, where every joint has 6 channels).
2D output follows nodes/kinematics.py: image pixels, x right, y down, radians, theta > 0 clockwise on
screen. A 2D doll written as BVH maps image (x, y) to BVH (x, -y, 0) and theta to Zrotation =
-degrees(theta).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nodes.geometry import polygon_centroid
from nodes.kinematics import Doll, Part, PoseTrajectory, rotation, world_transforms


@dataclass
class Joint:
    name: str
    parent: int | None  # index into BvhMotion.joints
    offset: np.ndarray  # (3,)
    channels: list[str]
    end_site: np.ndarray | None = None  # (3,) offset of an End Site child, if any
    channel_start: int = 0


@dataclass
class BvhMotion:
    """A parsed BVH file: joints in file order (parents first), channel values (F, C), frame time (s)."""

    joints: list[Joint]
    values: np.ndarray
    frame_time: float
    meta: dict = field(default_factory=dict)

    @property
    def fps(self) -> float:
        """Frames per second; 1 / frame time, snapped to a whole number when within 0.01% of one
        (files print 0.0333333 for 30 fps)."""
        fps = 1.0 / self.frame_time
        return float(round(fps)) if abs(fps - round(fps)) < 1e-4 * fps else fps

    def index(self, name: str) -> int:
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        raise KeyError(name)

    def find(self, *candidates: str) -> int | None:
        """Index of the first joint whose name matches one of ``candidates`` (case-insensitive)."""
        lowered = {j.name.lower(): i for i, j in enumerate(self.joints)}
        for c in candidates:
            if c.lower() in lowered:
                return lowered[c.lower()]
        return None

    def children(self, index: int) -> list[int]:
        return [i for i, j in enumerate(self.joints) if j.parent == index]


# --- parsing ---------------------------------------------------------------------------------
def parse_bvh(text: str) -> BvhMotion:
    """Parse BVH text. Raises ValueError naming the line of a malformed hierarchy or motion block."""
    lines = text.splitlines()
    joints: list[Joint] = []
    stack: list[int | None] = []
    pending: Joint | None = None
    in_end = False
    n_channels = 0
    i = 0
    while i < len(lines):
        tok = lines[i].split()
        i += 1
        if not tok:
            continue
        key = tok[0].upper()
        if key == "HIERARCHY":
            continue
        if key in ("ROOT", "JOINT"):
            if len(tok) < 2:
                raise ValueError(f"line {i}: {key} without a name")
            parent = stack[-1] if stack else None
            if key == "ROOT" and joints:
                raise ValueError(f"line {i}: a second ROOT")
            pending = Joint(tok[1], parent, np.zeros(3), [])
            joints.append(pending)
        elif key == "END":
            in_end = True
        elif key == "{":
            stack.append(None if in_end else len(joints) - 1)
        elif key == "}":
            if not stack:
                raise ValueError(f"line {i}: unbalanced '}}'")
            top = stack.pop()
            if top is None:
                in_end = False
        elif key == "OFFSET":
            try:
                off = np.array([float(v) for v in tok[1:4]])
            except ValueError:
                raise ValueError(f"line {i}: bad OFFSET {' '.join(tok[1:])!r}") from None
            if off.shape != (3,):
                raise ValueError(f"line {i}: OFFSET needs 3 numbers")
            if in_end:
                joints[-1].end_site = off
            else:
                joints[-1].offset = off
        elif key == "CHANNELS":
            count = int(tok[1])
            names = tok[2 : 2 + count]
            if len(names) != count:
                raise ValueError(f"line {i}: CHANNELS {count} lists {len(names)} names")
            joints[-1].channels = names
            joints[-1].channel_start = n_channels
            n_channels += count
        elif key == "MOTION":
            break
        else:
            raise ValueError(f"line {i}: unexpected {tok[0]!r} in HIERARCHY")
    if not joints:
        raise ValueError("no ROOT joint: not a BVH file")
    if stack:
        raise ValueError("HIERARCHY ends with unclosed '{'")
    frames, frame_time = None, None
    while i < len(lines):
        line = lines[i].strip()
        i += 1
        if line.lower().startswith("frames:"):
            frames = int(line.split(":")[1])
        elif line.lower().startswith("frame time:"):
            frame_time = float(line.split(":")[1])
            break
    if frames is None or frame_time is None or frame_time <= 0:
        raise ValueError("MOTION block without 'Frames:' and a positive 'Frame Time:'")
    data = " ".join(lines[i:]).split()
    try:
        values = np.array([float(v) for v in data], dtype=np.float64)
    except ValueError:
        raise ValueError("MOTION block: a value is not a number") from None
    if values.size < frames * n_channels:
        raise ValueError(
            f"MOTION block: {frames} frames x {n_channels} channels expected, got {values.size} values"
        )
    values = values[: frames * n_channels].reshape(frames, n_channels)
    return BvhMotion(joints, values, frame_time)


def read_bvh(path: Path) -> BvhMotion:
    return parse_bvh(Path(path).read_text())


# --- forward kinematics ----------------------------------------------------------------------
def _axis_rotation(axis: str, degrees: np.ndarray) -> np.ndarray:
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    if axis == "X":
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "Y":
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    else:
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return np.stack([np.stack(r, -1) for r in rows], -2)


def joint_positions(motion: BvhMotion) -> tuple[np.ndarray, np.ndarray]:
    """World positions (F, J, 3) of every joint and (F, J, 3) of End Sites (NaN where none)."""
    F = motion.values.shape[0]
    J = len(motion.joints)
    rot = np.zeros((F, J, 3, 3))
    pos = np.zeros((F, J, 3))
    ends = np.full((F, J, 3), np.nan)
    for j, joint in enumerate(motion.joints):
        local_t = np.broadcast_to(joint.offset, (F, 3)).copy()
        local_r = np.broadcast_to(np.eye(3), (F, 3, 3)).copy()
        for k, ch in enumerate(joint.channels):
            col = motion.values[:, joint.channel_start + k]
            axis, kind = ch[0].upper(), ch[1:].lower()
            if kind == "position":
                local_t[:, "XYZ".index(axis)] = col
            elif kind == "rotation":
                local_r = local_r @ _axis_rotation(axis, col)
        if joint.channels and not any(c.lower().endswith("position") for c in joint.channels):
            local_t = np.broadcast_to(joint.offset, (F, 3)).copy()
        if joint.parent is None:
            rot[:, j], pos[:, j] = local_r, local_t
        else:
            p = joint.parent
            pos[:, j] = pos[:, p] + np.einsum("fij,fj->fi", rot[:, p], local_t)
            rot[:, j] = rot[:, p] @ local_r
        if joint.end_site is not None:
            ends[:, j] = pos[:, j] + np.einsum("fij,j->fi", rot[:, j], joint.end_site)
    return pos, ends


# --- writing a 2D doll as BVH ------------------------------------------------------------------
def _leaf_tip(part: Part) -> np.ndarray:
    """Local point farthest from the part's pivot: where its BVH End Site goes."""
    d = np.linalg.norm(part.polygon, axis=1)
    return part.polygon[int(np.argmax(d))]


def doll_to_bvh(doll: Doll, pose: PoseTrajectory, scale: float = 1.0) -> str:
    """BVH text of a 2D doll and pose: one joint per part, Z rotations only (X, Y channels are 0).

    The root joint carries Xposition Yposition Zposition (root.x, -root.y, 0) x scale; every joint's
    OFFSET is its pivot in the parent's frame (x, -y, 0) x scale; Zrotation = -degrees(theta).
    """
    cols = {c: i for i, c in enumerate(pose.columns)}
    lines = ["HIERARCHY"]

    def emit(name: str, depth: int) -> None:
        part = doll.part(name)
        pad = "  " * depth
        if part.parent is None:
            lines.append(f"{pad}ROOT {name}")
            off = np.zeros(2)
        else:
            lines.append(f"{pad}JOINT {name}")
            off = part.pivot * scale
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {off[0]:.6f} {-off[1]:.6f} 0.000000")
        if part.parent is None:
            lines.append(
                f"{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            )
        else:
            lines.append(f"{pad}  CHANNELS 3 Zrotation Xrotation Yrotation")
        kids = doll.children(name)
        for child in kids:
            emit(child, depth + 1)
        if not kids:
            tip = _leaf_tip(part) * scale
            lines.append(f"{pad}  End Site")
            lines.append(f"{pad}  {{")
            lines.append(f"{pad}    OFFSET {tip[0]:.6f} {-tip[1]:.6f} 0.000000")
            lines.append(f"{pad}  }}")
        lines.append(f"{pad}}}")

    emit(doll.root.name, 0)
    order = []

    def collect(name: str) -> None:  # the channel order of the hierarchy (depth first)
        order.append(name)
        for child in doll.children(name):
            collect(child)

    collect(doll.root.name)
    lines.append("MOTION")
    lines.append(f"Frames: {len(pose)}")
    lines.append(f"Frame Time: {1.0 / pose.fps:.8f}")
    v = pose.values
    for t in range(len(pose)):
        row = []
        for name in order:
            deg = -math.degrees(v[t, cols[f"{name}.theta"]])
            if name == doll.root.name:
                row += [v[t, cols["root.x"]] * scale, -v[t, cols["root.y"]] * scale, 0.0]
            row += [deg, 0.0, 0.0]
        lines.append(" ".join(f"{x:.6f}" for x in row))
    return "\n".join(lines) + "\n"


def is_planar_chain(motion: BvhMotion) -> bool:
    """True for a BVH written by ``doll_to_bvh`` (or any chain rotating about Z only, in z = 0)."""
    for j in motion.joints:
        if abs(j.offset[2]) > 1e-9:
            return False
        for k, ch in enumerate(j.channels):
            col = motion.values[:, j.channel_start + k]
            if ch.lower() in ("xrotation", "yrotation", "zposition") and np.any(np.abs(col) > 1e-9):
                return False
    return True


def planar_bvh_to_doll(motion: BvhMotion, scale: float = 1.0) -> tuple[Doll, PoseTrajectory]:
    """Invert ``doll_to_bvh``: a Z-rotation chain back to a 2D doll (limb-shaped polygons) and pose."""
    parts, cols = [], []
    thetas, root_xy = [], None
    for j, joint in enumerate(motion.joints):
        kids = motion.children(j)
        if kids:
            tip = np.mean([motion.joints[k].offset for k in kids], axis=0)
        elif joint.end_site is not None:
            tip = joint.end_site
        else:
            tip = np.array([0.0, -10.0, 0.0])
        tip2 = np.array([tip[0], -tip[1]]) / scale
        length = max(float(np.linalg.norm(tip2)), 1.0)
        poly = _bone_polygon(length, 0.3 * length) @ _rot_onto(tip2).T
        if joint.parent is None:
            c = poly.mean(axis=0) * 0  # the root's origin is its position channel
            parts.append(Part(joint.name, None, poly - c, None, 0))
        else:
            off = np.array([joint.offset[0], -joint.offset[1]]) / scale
            parts.append(Part(joint.name, motion.joints[joint.parent].name, poly, off, 0))
        chan = {c.lower(): joint.channel_start + k for k, c in enumerate(joint.channels)}
        z = (
            motion.values[:, chan["zrotation"]]
            if "zrotation" in chan
            else np.zeros(len(motion.values))
        )
        thetas.append(-np.radians(z))
        if joint.parent is None:
            x = motion.values[:, chan["xposition"]] if "xposition" in chan else np.zeros(len(z))
            y = motion.values[:, chan["yposition"]] if "yposition" in chan else np.zeros(len(z))
            root_xy = (x / scale, -y / scale)
        cols.append(f"{joint.name}.theta")
    for rank, p in enumerate(parts):
        p.depth = rank
    doll = Doll(parts, motion.fps, meta={"source": "bvh (planar chain)"})
    values = np.stack([root_xy[0], root_xy[1], *thetas], 1)
    return doll, PoseTrajectory(["root.x", "root.y"] + cols, values, motion.fps)


def _rot_onto(direction: np.ndarray) -> np.ndarray:
    """Rotation taking local +y onto ``direction`` (2,)."""
    return rotation(math.atan2(-direction[0], direction[1]))


def _bone_polygon(
    length: float, width: float, back: float = 0.12, forward: float = 0.06
) -> np.ndarray:
    """A tapered limb along local +y from the joint (0, 0) to (0, length), rounded ends."""
    top, bot = -back * length, length * (1 + forward)
    w0, w1 = width / 2, width * 0.38
    arc_top = [
        (w0 * math.cos(a), top + w0 * 0.5 * math.sin(a))
        for a in np.linspace(math.pi, 2 * math.pi, 5)
    ]
    arc_bot = [(w1 * math.cos(a), bot + w1 * 0.5 * math.sin(a)) for a in np.linspace(0, math.pi, 5)]
    return np.array(arc_top + arc_bot)


# --- projecting a human skeleton onto a plane ------------------------------------------------
SEGMENTS = {  # part suffix -> (start joint candidates, end joint candidates) per side "{s}" L/R
    "thigh": (
        ["UpperLeg_{s}", "{side}UpLeg", "{side}Thigh", "{side}Hip"],
        ["LowerLeg_{s}", "{side}Leg", "{side}Shin", "{side}Knee"],
    ),
    "shin": (
        ["LowerLeg_{s}", "{side}Leg", "{side}Shin", "{side}Knee"],
        ["Foot_{s}", "{side}Foot", "{side}Ankle"],
    ),
    "foot": (
        ["Foot_{s}", "{side}Foot", "{side}Ankle"],
        ["Toes_{s}", "{side}ToeBase", "{side}Toe", "{side}Toes"],
    ),
    "upper_arm": (
        ["UpperArm_{s}", "{side}Arm", "{side}UpperArm", "{side}Shoulder"],
        ["LowerArm_{s}", "{side}ForeArm", "{side}Elbow"],
    ),
    "forearm": (
        ["LowerArm_{s}", "{side}ForeArm", "{side}Elbow"],
        ["Hand_{s}", "{side}Hand", "{side}Wrist"],
    ),
}
TORSO = (["Hips", "Pelvis", "hip"], ["Neck", "Neck1", "Head", "Chest", "Spine2"])
HEAD = ["Head"]
WIDTH = {"thigh": 0.30, "shin": 0.24, "foot": 0.42, "upper_arm": 0.27, "forearm": 0.22}


def _candidates(names: list[str], s: str) -> list[str]:
    side = "Left" if s == "L" else "Right"
    return [n.format(s=s, side=side) for n in names]


def _horizontal(v: np.ndarray) -> np.ndarray:
    h = np.array([v[0], 0.0, v[2]])
    n = np.linalg.norm(h)
    return h / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])


def projection_axes(
    motion: BvhMotion, pos: np.ndarray, plane: str = "auto"
) -> tuple[np.ndarray, np.ndarray, str]:
    """(e_x (3,), e_z (3,), plane used): image x axis and the camera's viewing direction, in BVH space.

    Image y is -Y (down). ``travel``: e_x along the principal axis of the Hips' ground-plane path
    (PCA), pointing the way it travels. ``sagittal``: e_x along the body's forward direction (toes
    minus ankles), for a figure that does not travel. ``frontal``: the camera faces the body, e_x
    along its left side (the figure's left appears on the image right). ``xy``/``zy``: e_x = X or Z.
    ``auto``: travel if the Hips' path spans more than half a leg length, else frontal.
    """
    up = np.array([0.0, 1.0, 0.0])
    hips = motion.find(*TORSO[0])
    hips = 0 if hips is None else hips
    path = pos[:, hips][:, [0, 2]]
    leg = _leg_length(motion, pos)
    if plane == "auto":
        span = np.ptp(path @ _pca_axis(path), axis=0) if len(path) > 1 else 0.0
        plane = "travel" if span > 0.5 * leg else "frontal"
    forward = _forward(motion, pos)
    if plane == "travel":
        axis2 = _pca_axis(path)
        if (path[-1] - path[0]) @ axis2 < 0:
            axis2 = -axis2
        e_x = np.array([axis2[0], 0.0, axis2[1]])
    elif plane == "sagittal":
        e_x = forward
    elif plane == "frontal":
        e_x = np.cross(up, forward)  # the figure's left when it faces `forward`, to the image right
        e_x = _horizontal(e_x)
        # the camera looks along -forward; keep (e_x, -up, view) right-handed
    elif plane == "xy":
        e_x = np.array([1.0, 0.0, 0.0])
    elif plane == "zy":
        e_x = np.array([0.0, 0.0, 1.0])
    else:
        raise ValueError(
            f"unknown projection plane {plane!r} (auto, travel, sagittal, frontal, xy, zy)"
        )
    e_z = np.cross(e_x, -up)
    return e_x, e_z, plane


def _pca_axis(points: np.ndarray) -> np.ndarray:
    centred = points - points.mean(0)
    if np.allclose(centred, 0):
        return np.array([1.0, 0.0])
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return vt[0]


def _leg_length(motion: BvhMotion, pos: np.ndarray) -> float:
    a = motion.find(*_candidates(SEGMENTS["thigh"][0], "L"))
    b = motion.find(*_candidates(SEGMENTS["shin"][1], "L"))
    if a is None or b is None:
        return float(np.ptp(pos[0, :, 1])) * 0.5 + 1e-9
    return float(np.median(np.linalg.norm(pos[:, a] - pos[:, b], axis=1)))


def _forward(motion: BvhMotion, pos: np.ndarray) -> np.ndarray:
    """Body forward direction (horizontal unit): mean of toes minus ankles, else across the hips."""
    vecs = []
    for s in "LR":
        a = motion.find(*_candidates(SEGMENTS["foot"][0], s))
        b = motion.find(*_candidates(SEGMENTS["foot"][1], s))
        if a is not None and b is not None:
            vecs.append((pos[:, b] - pos[:, a]).mean(0))
    if vecs:
        return _horizontal(np.mean(vecs, 0))
    return np.array([0.0, 0.0, 1.0])


@dataclass
class _Segment:
    name: str
    parent: str | None
    start: np.ndarray  # (F, 2) projected, image coords
    end: np.ndarray  # (F, 2)
    depth_z: float
    width: float
    axis: np.ndarray  # local direction of the bone: (0, 1) limbs hang down, (0, -1) torso goes up


def bvh_to_doll(
    motion: BvhMotion,
    plane: str = "auto",
    scale: float | None = None,
    origin: tuple[float, float] | None = None,
    frame_size: tuple[int, int] | None = None,
    height_fraction: float = 0.62,
    follow: bool = False,
    fps: float | None = None,
    start: int = 0,
    frames: int | None = None,
) -> tuple[Doll, PoseTrajectory, dict]:
    """2D doll + pose of a human BVH skeleton projected onto a plane (see ``projection_axes``).

    Parts: torso (root: Hips -> Neck, with the head), and per side L/R: thigh, shin, foot, upper_arm,
    forearm. Each part's length and each pivot (in the parent's frame) are the medians over the clip
    of the projected skeleton; angles are the projected bones' directions. Pixels: ``scale`` px per
    BVH unit (or, with ``frame_size``, the figure is ``height_fraction`` of the frame height) and
    ``origin`` = image position of the Hips' first ground point (default: frame centre / floor at
    0.92 of the height). ``follow`` removes the root's mean horizontal velocity (a panning camera;
    meta["camera_x"] holds the pan per frame). ``fps`` resamples (linear) to another frame rate;
    ``start``/``frames`` select output frames. meta: plane, axes, fit residual (px), floor_y,
    contact per foot, far side.
    """
    pos3, ends3 = joint_positions(motion)
    e_x, e_z, used = projection_axes(motion, pos3, plane)
    up = np.array([0.0, 1.0, 0.0])
    out_fps = motion.fps if fps is None else float(fps)
    if out_fps != motion.fps or start or frames is not None:
        pos3, ends3 = _resample(pos3, ends3, motion.fps, out_fps, start, frames)

    def proj(p: np.ndarray) -> np.ndarray:
        return np.stack([p @ e_x, -(p @ up)], -1)

    def joint_track(cands: list[str]) -> tuple[np.ndarray, float] | None:
        j = motion.find(*cands)
        if j is None:
            return None
        return proj(pos3[:, j]), float(np.mean(pos3[:, j] @ e_z))

    segs: list[_Segment] = []
    hips = joint_track(TORSO[0])
    neck = joint_track(TORSO[1])
    if hips is None or neck is None:
        raise ValueError(
            f"BVH skeleton has no hips/neck joints (joints: {[j.name for j in motion.joints][:12]}...)"
        )
    segs.append(_Segment("torso", None, hips[0], neck[0], hips[1], 0.5, np.array([0.0, -1.0])))
    for s in "LR":
        for part, parent in (
            ("thigh", "torso"),
            ("shin", "thigh"),
            ("foot", "shin"),
            ("upper_arm", "torso"),
            ("forearm", "upper_arm"),
        ):
            a = joint_track(_candidates(SEGMENTS[part][0], s))
            b = joint_track(_candidates(SEGMENTS[part][1], s))
            if a is None or b is None:
                raise ValueError(f"BVH skeleton: no joints for the {part} of side {s}")
            pname = parent if parent == "torso" else f"{parent}_{s}"
            segs.append(
                _Segment(
                    f"{part}_{s}",
                    pname,
                    a[0],
                    b[0],
                    0.5 * (a[1] + b[1]),
                    WIDTH[part],
                    np.array([0.0, 1.0]),
                )
            )
    head_j = motion.find(*HEAD)
    head_top = None
    if head_j is not None:
        head_top = proj(np.where(np.isnan(ends3[:, head_j]), pos3[:, head_j], ends3[:, head_j]))

    # pixels: scale, then the origin
    raw_all = np.concatenate([np.concatenate([g.start, g.end]) for g in segs])
    if scale is None:
        if frame_size is None:
            scale = 1.0
        else:
            standing = np.ptp(
                np.concatenate([s_.start[:1] for s_ in segs] + [s_.end[:1] for s_ in segs])[:, 1]
            )
            standing *= 1.15  # head above the neck joint
            scale = height_fraction * frame_size[1] / max(standing, 1e-9)
    floor_raw = float(np.percentile(raw_all[:, 1], 99.5))
    if origin is None:
        if frame_size is None:
            origin = (0.0, 0.0)
        else:
            origin = (frame_size[0] / 2.0, 0.93 * frame_size[1])
    hx0 = float(segs[0].start[0, 0])
    T = len(segs[0].start)
    tt = np.arange(T) / out_fps
    hx = segs[0].start[:, 0]
    if follow and T > 1:
        slope, icpt = np.polyfit(tt, hx, 1)
        camera_raw = icpt + slope * tt
        hx0_ref = camera_raw
    else:
        mid = 0.5 * (hx.min() + hx.max()) if frame_size is not None else hx0
        hx0_ref = np.full(T, mid)
        camera_raw = np.zeros(T)

    def to_px(p: np.ndarray) -> np.ndarray:  # (T, 2) raw projected -> image px
        return np.stack(
            [(p[:, 0] - hx0_ref) * scale + origin[0], (p[:, 1] - floor_raw) * scale + origin[1]], 1
        )

    for g in segs:
        g.start, g.end = to_px(g.start), to_px(g.end)
    if head_top is not None:
        head_top = to_px(head_top)

    # rigid doll: part lengths, pivots in parent frames (medians), world angles per frame
    phi = {}
    for g in segs:
        v = g.end - g.start
        phi[g.name] = np.unwrap(np.arctan2(-v[:, 0], v[:, 1]) - math.atan2(-g.axis[0], g.axis[1]))
    lengths = {g.name: float(np.median(np.linalg.norm(g.end - g.start, axis=1))) for g in segs}
    byname = {g.name: g for g in segs}
    torso = byname["torso"]
    L = lengths["torso"]
    torso_poly_hips = _torso_polygon(L, head_top, torso, phi["torso"])
    c_local = polygon_centroid(torso_poly_hips)
    parts: list[Part] = []
    depth_rank = _depth_ranks(segs)
    parts.append(Part("torso", None, torso_poly_hips - c_local, None, depth_rank["torso"]))
    origin_of = {"torso": torso.start + np.einsum("tij,j->ti", rotation(phi["torso"]), c_local)}
    for g in segs[1:]:
        Rp = rotation(phi[g.parent])
        local = np.einsum("tji,tj->ti", Rp, g.start - origin_of[g.parent])  # R^T (start - origin)
        pivot = np.median(local, axis=0)
        if g.name.startswith("foot"):
            poly = _foot_polygon(lengths[g.name])
        else:
            poly = _bone_polygon(lengths[g.name], g.width * lengths[g.name])
        parts.append(Part(g.name, g.parent, poly, pivot, depth_rank[g.name]))
        origin_of[g.name] = g.start
    doll = Doll(parts, out_fps, meta={"source": "bvh", "plane": used})
    cols = doll.pose_columns()
    values = np.zeros((T, len(cols)))
    values[:, 0:2] = origin_of["torso"]
    values[:, 2] = phi["torso"]
    for k, p in enumerate(parts[1:], start=3):
        values[:, k] = phi[p.name] - phi[p.parent]
    pose = PoseTrajectory(cols, values, out_fps, 0)
    # fit residual: FK joints vs projected joints
    world = world_transforms(doll, values, cols)
    resid = [np.linalg.norm(world[g.name][1] - g.start, axis=1) for g in segs[1:]]
    meta = {
        "plane": used,
        "e_x": e_x.tolist(),
        "view": e_z.tolist(),
        "scale_px_per_unit": float(scale),
        "fit_rms_px": float(np.sqrt(np.mean(np.concatenate(resid) ** 2))),
        "camera_x": ((camera_raw - (camera_raw[0] if follow else 0.0)) * scale).tolist()
        if follow
        else [0.0] * T,
        "far_parts": [p.name for p in parts if p.depth > depth_rank["torso"]],
    }
    floor_y, contact = _foot_contact(doll, pose, np.asarray(meta["camera_x"]))
    meta["floor_y"] = floor_y
    meta["contact"] = contact
    return doll, pose, meta


def _resample(pos3, ends3, fps_in, fps_out, start, frames):
    n_in = pos3.shape[0]
    total = int(math.floor((n_in - 1) * fps_out / fps_in)) + 1
    stop = total if frames is None else min(total, start + frames)
    if start >= stop:
        raise ValueError(
            f"frame range start={start} is past the motion's {total} frames at {fps_out} fps"
        )
    t = np.arange(start, stop) / fps_out * fps_in
    i0 = np.clip(np.floor(t).astype(int), 0, n_in - 1)
    i1 = np.clip(i0 + 1, 0, n_in - 1)
    w = (t - i0)[:, None, None]
    return pos3[i0] * (1 - w) + pos3[i1] * w, ends3[i0] * (1 - w) + ends3[i1] * w


def _torso_polygon(L: float, head_top, torso: _Segment, phi: np.ndarray) -> np.ndarray:
    """Torso with neck and head, local frame: hips at the origin, neck at (0, -L)."""
    if head_top is not None:
        local = np.einsum("tji,tj->ti", rotation(phi), head_top - torso.start)
        head_len = float(np.clip(np.median(-local[:, 1]) - L, 0.15 * L, 0.6 * L))
    else:
        head_len = 0.35 * L
    hr = max(0.5 * head_len, 0.16 * L)
    hc = -(L + 0.2 * L + 0.2 * hr)
    pts = [
        (-0.2 * L, 0.1 * L),
        (-0.25 * L, -0.5 * L),
        (-0.22 * L, -0.9 * L),
        (-0.07 * L, -1.02 * L),
    ]
    a0 = math.asin(min(0.99, 0.07 * L / hr))
    for a in np.linspace(math.pi / 2 + a0 + 0.2, 2.5 * math.pi - a0 - 0.2, 14):
        pts.append((hr * math.cos(a), hc + hr * math.sin(a)))
    pts += [(0.07 * L, -1.02 * L), (0.22 * L, -0.9 * L), (0.25 * L, -0.5 * L), (0.2 * L, 0.1 * L)]
    return np.array(pts)


def _foot_polygon(length: float) -> np.ndarray:
    """Foot along local +y from the ankle (0, 0) to the toe joint (0, length), sole on local +x side."""
    L = length
    return np.array(
        [
            [-0.25 * L, -0.2 * L],
            [0.25 * L, -0.3 * L],
            [0.45 * L, 0.1 * L],
            [0.3 * L, 1.25 * L],
            [0.05 * L, 1.3 * L],
            [-0.15 * L, 0.9 * L],
            [-0.3 * L, 0.2 * L],
        ]
    )


def _depth_ranks(segs: list[_Segment]) -> dict[str, int]:
    """Depth 0 = nearest: near side's arm, its leg, torso, far leg, far arm (by mean view depth)."""
    z = {s: np.mean([g.depth_z for g in segs if g.name.endswith("_" + s)]) for s in "LR"}
    near, far = ("L", "R") if z["L"] < z["R"] else ("R", "L")
    order = [
        f"forearm_{near}",
        f"upper_arm_{near}",
        f"foot_{near}",
        f"shin_{near}",
        f"thigh_{near}",
        "torso",
        f"thigh_{far}",
        f"shin_{far}",
        f"foot_{far}",
        f"upper_arm_{far}",
        f"forearm_{far}",
    ]
    return {n: i for i, n in enumerate(order)}


def _foot_contact(
    doll: Doll, pose: PoseTrajectory, camera_x: np.ndarray
) -> tuple[float, dict[str, np.ndarray]]:
    """Floor line (px, image y) and per foot: on the floor (lowest point within 6% of a leg of the
    floor line, and moving slower than 1.2 legs/s over the ground, i.e. with the camera pan added)."""
    world = world_transforms(doll, pose.values, pose.columns)
    feet = [p for p in doll.parts if p.name.startswith("foot")]
    lows = {}
    for p in feet:
        R, t = world[p.name]
        poly = np.einsum("tij,kj->tki", R, p.polygon) + t[:, None]
        lows[p.name] = poly
    floor_y = float(np.percentile(np.concatenate([v[:, :, 1].max(1) for v in lows.values()]), 95))
    leg = sum(np.linalg.norm(doll.part(n).pivot) for n in ("shin_L", "foot_L"))
    contact = {}
    for name, poly in lows.items():
        low = poly[:, :, 1].max(1)
        centre = poly.mean(1) + np.stack([camera_x, np.zeros_like(camera_x)], 1)
        speed = np.zeros(len(low))
        if len(low) > 2:
            speed = np.linalg.norm(np.gradient(centre, axis=0), axis=1) * pose.fps
        contact[name] = (low > floor_y - 0.06 * leg) & (speed < 1.2 * leg)
    return floor_y, contact


def write_bvh(path: Path, doll: Doll, pose: PoseTrajectory, scale: float = 1.0) -> None:
    Path(path).write_text(doll_to_bvh(doll, pose, scale))
