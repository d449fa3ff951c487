"""A still of the 3D scene, drawn with matplotlib from what a recording carries (`rig render`).

    path = render_run("recordings/<run>", out="docs/scene.png")   # at the peak swing by default

Nothing is redrawn from the rig's own state: the picture is made of the recording's
`viz/tf` (foxglove.FrameTransforms) and the SceneUpdate entities on `viz/scene`,
`viz/vehicle` and `viz/trail`, decoded from run.mcap and placed with the recorded transform
tree (map -> world -> body -> payload), the way Foxglove's 3D panel places them. Cubes,
cylinders, spheres, lines, arrows and texts are drawn; other primitives are not used by
the rig. Two views: a perspective one and a side view onto the North-Up plane.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from rig.errors import RecordingError
from rig.record import iter_raw
from rig.viz.scene import SCENE_TOPIC, TF_TOPIC, TRAIL_TOPIC, VEHICLE_TOPIC

_SCENES = (VEHICLE_TOPIC, TRAIL_TOPIC, SCENE_TOPIC)


def _rot(q: dict[str, float]) -> np.ndarray:
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _mat(pose_or_tf: dict[str, Any]) -> np.ndarray:
    """4x4 homogeneous transform of a foxglove Pose or FrameTransform."""
    t = pose_or_tf.get("position", pose_or_tf.get("translation"))
    q = pose_or_tf.get("orientation", pose_or_tf.get("rotation"))
    m = np.eye(4)
    m[:3, :3] = _rot(q)
    m[:3, 3] = [t["x"], t["y"], t["z"]]
    return m


def frame_poses(tf: dict[str, Any], root: str = "map") -> dict[str, np.ndarray]:
    """Each frame's pose in `root`, chained through a FrameTransforms message."""
    parent = {t["child_frame_id"]: (t["parent_frame_id"], _mat(t)) for t in tf["transforms"]}
    out = {root: np.eye(4)}

    def pose(frame: str, depth: int = 0) -> np.ndarray:
        if frame in out:
            return out[frame]
        if frame not in parent or depth > 16:
            raise RecordingError(f"viz/tf: no transform chain from {root} to frame {frame!r}")
        p, m = parent[frame]
        out[frame] = pose(p, depth + 1) @ m
        return out[frame]

    for f in parent:
        pose(f)
    return out


def _pts(m: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ m[:3, :3].T + m[:3, 3]


def _rgba(c: dict[str, float]) -> tuple[float, float, float, float]:
    return (c["r"], c["g"], c["b"], c["a"])


def _box(ax: Any, m: np.ndarray, size: dict[str, float], color: Any) -> None:
    s = np.array([size["x"], size["y"], size["z"]]) / 2
    c = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * s
    v = _pts(m, c)
    faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    ax.add_collection3d(Poly3DCollection([v[f] for f in faces], facecolors=color, edgecolors=color))


def _disc(ax: Any, m: np.ndarray, size: dict[str, float], color: Any) -> None:
    a = np.linspace(0, 2 * np.pi, 32)
    ring = np.c_[size["x"] / 2 * np.cos(a), size["y"] / 2 * np.sin(a), np.zeros_like(a)]
    ax.add_collection3d(Poly3DCollection([_pts(m, ring)], facecolors=color, edgecolors=color))


def _sphere(ax: Any, m: np.ndarray, size: dict[str, float], color: Any) -> None:
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, np.pi, 10))
    p = np.c_[np.cos(u).ravel() * np.sin(v).ravel() * size["x"] / 2,
              np.sin(u).ravel() * np.sin(v).ravel() * size["y"] / 2, np.cos(v).ravel() * size["z"] / 2]
    w = _pts(m, p)
    ax.plot_surface(w[:, 0].reshape(u.shape), w[:, 1].reshape(u.shape), w[:, 2].reshape(u.shape),
                    color=color, shade=True, linewidth=0)


def _inside(w: np.ndarray, box: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """The leading points of a polyline that are inside `box` (matplotlib 3D does not clip)."""
    if box is None:
        return w
    ok = np.all((w >= box[0]) & (w <= box[1]), axis=1)
    first_out = int(np.argmin(ok)) if not ok.all() else len(w)
    return w[:first_out]


def draw_entity(ax: Any, e: dict[str, Any], frames: dict[str, np.ndarray], *, texts: bool = True,
                box: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """Draw one foxglove.SceneEntity in the root frame (lines cut at the edge of `box`)."""
    f = frames.get(e["frame_id"])
    if f is None:
        return
    for c in e["cubes"]:
        _box(ax, f @ _mat(c["pose"]), c["size"], _rgba(c["color"]))
    for c in e["cylinders"]:
        _disc(ax, f @ _mat(c["pose"]), c["size"], _rgba(c["color"]))
    for s in e["spheres"]:
        _sphere(ax, f @ _mat(s["pose"]), s["size"], _rgba(s["color"]))
    for ln in e["lines"]:
        p = np.array([[q["x"], q["y"], q["z"]] for q in ln["points"]])
        if len(p) >= 2:
            w = _inside(_pts(f @ _mat(ln["pose"]), p), box)
            if len(w) >= 2:
                ax.plot(w[:, 0], w[:, 1], w[:, 2], color=_rgba(ln["color"]),
                        lw=max(1.0, 150 * ln["thickness"]))
    for a in e["arrows"]:
        m = f @ _mat(a["pose"])
        length = a["shaft_length"] + a["head_length"]
        w = _pts(m, np.array([[0.0, 0, 0], [length, 0, 0]]))
        ax.quiver(w[0, 0], w[0, 1], w[0, 2], *(w[1] - w[0]), color=_rgba(a["color"]), lw=2,
                  arrow_length_ratio=min(0.5, a["head_length"] / max(length, 1e-6)))
    if texts:
        for t in e["texts"]:
            w = _pts(f @ _mat(t["pose"]), np.zeros((1, 3)))[0]
            ax.text(w[0], w[1], w[2], t["text"], fontsize=8, color="black")


def scene_at(path: str | Path, t_ns: int | None = None) -> tuple[dict[str, Any], list[dict[str, Any]], int]:
    """The FrameTransforms and the scene entities in effect at log time `t_ns` (default:
    the peak payload swing), and that time in ns after the first scene message."""
    p = Path(path)
    if t_ns is None:
        best = (-1.0, 0)
        for _topic, m in iter_raw(p, ["sim/payload"]):
            sw = abs(json.loads(m.data).get("swing_n", 0.0))
            if sw > best[0]:
                best = (sw, m.log_time)
        t_ns = best[1]
    tf: dict[str, Any] | None = None
    ents: dict[tuple[str, str], dict[str, Any]] = {}
    first: int | None = None
    for topic, m in iter_raw(p, [TF_TOPIC, *_SCENES]):
        first = m.log_time if first is None else first
        if m.log_time > t_ns:
            break
        d = json.loads(m.data)
        if topic == TF_TOPIC:
            tf = d
        else:
            for e in d["entities"]:
                ents[(topic, e["id"])] = e  # a newer entity with the same id replaces it
    if tf is None:
        raise RecordingError(f"{p}: no 3D scene (viz/tf) before t = {t_ns / 1e9:.2f} s; "
                             "was it recorded with foxglove.scene_hz 0?")
    return tf, list(ents.values()), t_ns - (first or 0)


def render_run(run: str | Path, out: str | Path, t_s: float | None = None, span_m: float = 1.2) -> Path:
    """Render the scene of a recording (a run dir or run.mcap) to a PNG; returns its path."""
    p = Path(run)
    mcap = p / "run.mcap" if p.is_dir() else p
    t_ns = None
    if t_s is not None:  # seconds after the first scene message
        first = next((m.log_time for _t, m in iter_raw(mcap, [TF_TOPIC])), None)
        if first is None:
            raise RecordingError(f"{mcap}: no 3D scene (viz/tf)")
        t_ns = first + round(t_s * 1e9)
    tf, ents, t_used = scene_at(mcap, t_ns)
    frames = frame_poses(tf)
    centre = (frames["body"][:3, 3] + frames.get("payload", frames["body"])[:3, 3]) / 2
    box = (centre - span_m / 2, centre + span_m / 2)
    fig = plt.figure(figsize=(12, 6), dpi=120)
    for i, (title, elev, azim) in enumerate((("3D", 22.0, -60.0), ("side view: North (right) / Up", 0.0, 0.0))):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        for e in ents:
            draw_entity(ax, e, frames, texts=i == 0, box=box)
        ax.set_xlim(centre[0] - span_m / 2, centre[0] + span_m / 2)
        ax.set_ylim(centre[1] - span_m / 2, centre[1] + span_m / 2)
        ax.set_zlim(centre[2] - span_m / 2, centre[2] + span_m / 2)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlabel("East (m)")
        ax.set_ylabel("North (m)")
        ax.set_zlabel("Up (m)")
        ax.set_title(title)
        if i == 1:  # looking along East: its axis is edge-on
            ax.set_xticklabels([])
            ax.set_xlabel("")
    fig.suptitle(f"{mcap.parent.name}: the recorded 3D scene at t = {t_used / 1e9:.2f} s "
                 "(blue: velocity, green: setpoint, red: acc. setpoint, magenta: MPC plan)", fontsize=9)
    fig.tight_layout()
    out_p = Path(out)
    out_p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_p)
    plt.close(fig)
    return out_p
