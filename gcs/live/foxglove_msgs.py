"""A :class:`~gcs.live.view.ViewFrame` as Foxglove's well-known messages.

``foxglove.SceneUpdate`` (platform, legs, quadrotors, thrust arrows, ζ label)
and ``foxglove.FrameTransforms`` (every frame of :func:`gcs.live.scene.robot_scene`),
protobuf-encoded by the Foxglove SDK's own message classes, plus the JSON
plot topics (:class:`~gcs.live.view.AgentPlot`, :class:`~gcs.live.view.MarginPlot`).
The same bytes go to the live WebSocket (:mod:`gcs.live.server`) and into the
MCAP recording (:mod:`gcs.recorder.writer`), so one layout serves both.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    KeyValuePair,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)

from .scene import WORLD, RobotScene, quat_aligning
from .view import AgentPlot, MarginPlot, ViewFrame

__all__ = ["SCENE_TOPIC", "TF_TOPIC", "MARGIN_TOPIC", "agent_topic", "scene_update", "frame_transforms",
           "encode_frame", "json_schema_of", "THRUST_SCALE_M_PER_N"]

SCENE_TOPIC = "/fpr/scene"
TF_TOPIC = "/tf"
MARGIN_TOPIC = "/fpr/margin"
#: arrow length per newton of thrust (10 N -> 0.2 m)
THRUST_SCALE_M_PER_N = 0.02


def agent_topic(i: int) -> str:
    """Per-agent plot topic (estimate vs truth, setpoints, loop timing)."""
    return f"/fpr/agent/{i}/plot"


def _ts(t_ns: int) -> Timestamp:
    return Timestamp(int(t_ns // 1_000_000_000), int(t_ns % 1_000_000_000))


#: positions and quaternion components are rounded to multiples of 2^-16 (15 µm,
#: 1.5e-5): the low mantissa bits of the doubles become zeros, which zstd packs —
#: the 3D channels of a recording shrink by a third (docs/performance.md)
_QUANT = float(2**16)


def _r(x: float) -> float:
    return round(float(x) * _QUANT) / _QUANT


def _v(p: np.ndarray) -> Vector3:
    return Vector3(x=_r(p[0]), y=_r(p[1]), z=_r(p[2]))


def _q(q: np.ndarray) -> Quaternion:  # ours w first, Foxglove's x, y, z, w
    return Quaternion(x=_r(q[1]), y=_r(q[2]), z=_r(q[3]), w=_r(q[0]))


def _pose(p: np.ndarray, q: np.ndarray) -> Pose:
    return Pose(position=_v(p), orientation=_q(q))


def _c(rgba: tuple[float, float, float, float], alpha: float | None = None) -> Color:
    r, g, b, a = rgba
    return Color(r=r, g=g, b=b, a=a if alpha is None else alpha)


_Z = np.array([0.0, 0.0, 1.0])
_X = np.array([1.0, 0.0, 0.0])
_LEG = (0.35, 0.35, 0.4, 1.0)
_QUAD = (0.15, 0.2, 0.6, 1.0)
_THRUST = (0.95, 0.45, 0.05, 1.0)


def _entities(sc: RobotScene, t_ns: int) -> list[SceneEntity]:
    ghost = sc.name != "truth"
    alpha = 0.35 if ghost else None
    ts = _ts(t_ns)
    legs = []
    for a, b in zip(sc.joints, sc.tips, strict=True):
        d = b - a
        length = float(np.linalg.norm(d))
        legs.append(CylinderPrimitive(pose=_pose((a + b) / 2, quat_aligning(_Z, d)),
                                      size=Vector3(x=0.016, y=0.016, z=length), bottom_scale=1.0, top_scale=1.0,
                                      color=_c(_LEG, alpha)))
    w = 2.0 * sc.arm_length
    quads = [CubePrimitive(pose=_pose(p, q), size=Vector3(x=w, y=w, z=0.05), color=_c(_QUAD, alpha))
             for p, q in zip(sc.quad_pos, sc.quad_quat, strict=True)]
    balls = [SpherePrimitive(pose=_pose(b, np.array([1.0, 0, 0, 0])), size=Vector3(x=0.04, y=0.04, z=0.04),
                             color=_c(_LEG, alpha)) for b in sc.tips]
    arrows = []
    for p, d, f in zip(sc.quad_pos, sc.thrust_dir, sc.thrust_n, strict=True):
        if not math.isfinite(f) or f <= 0:
            continue
        total = f * THRUST_SCALE_M_PER_N
        head = min(0.06, 0.5 * total)
        arrows.append(ArrowPrimitive(pose=_pose(p, quat_aligning(_X, d)), shaft_length=total - head,
                                     shaft_diameter=0.015, head_length=head, head_diameter=0.04,
                                     color=_c(_THRUST, alpha)))
    label = "ζ n/a" if not math.isfinite(sc.zeta_n) else f"ζ {sc.zeta_n:.1f} N"
    above = sc.platform_pos + np.array([0.0, 0.0, 0.25])
    meta = [KeyValuePair(key="zeta_n", value=f"{sc.zeta_n:.4g}")]
    return [
        SceneEntity(timestamp=ts, frame_id=WORLD, id=f"{sc.name}/platform", metadata=meta,
                    cylinders=[CylinderPrimitive(pose=_pose(sc.platform_pos, sc.platform_quat),
                                                 size=Vector3(x=2 * sc.platform_radius, y=2 * sc.platform_radius,
                                                              z=0.02),
                                                 bottom_scale=1.0, top_scale=1.0, color=_c(sc.color, alpha))],
                    texts=[] if ghost else [TextPrimitive(pose=_pose(above, np.array([1.0, 0, 0, 0])), billboard=True,
                                                          font_size=14.0, scale_invariant=True,
                                                          color=_c(sc.color), text=label)]),
        SceneEntity(timestamp=ts, frame_id=WORLD, id=f"{sc.name}/legs", cylinders=legs, spheres=balls),
        SceneEntity(timestamp=ts, frame_id=WORLD, id=f"{sc.name}/quads", cubes=quads),
        SceneEntity(timestamp=ts, frame_id=WORLD, id=f"{sc.name}/thrust", arrows=arrows),
    ]


def scene_update(frame: ViewFrame) -> SceneUpdate:
    """Every robot of the frame as scene entities in the world frame."""
    return SceneUpdate(entities=[e for sc in frame.scenes for e in _entities(sc, frame.t_ns)])


def frame_transforms(frame: ViewFrame) -> FrameTransforms:
    """Every frame of every robot of the frame (world → platform → legs, marker; world → quads → cameras);
    the fixed ones (marker, cameras: Table D.1) only when ``frame.with_fixed``."""
    ts = _ts(frame.t_ns)
    return FrameTransforms(transforms=[
        FrameTransform(timestamp=ts, parent_frame_id=t.parent, child_frame_id=t.child,
                       translation=_v(t.translation), rotation=_q(t.quat))
        for sc in frame.scenes for t in sc.transforms if frame.with_fixed or not t.fixed])


def encode_frame(frame: ViewFrame) -> list[tuple[str, str, bytes]]:
    """``(topic, kind, bytes)`` of the frame: kind ``scene`` / ``tf`` (protobuf),
    ``agent`` / ``margin`` (JSON)."""
    out: list[tuple[str, str, bytes]] = []
    if frame.scenes:
        out.append((SCENE_TOPIC, "scene", scene_update(frame).encode()))
        out.append((TF_TOPIC, "tf", frame_transforms(frame).encode()))
    for a in frame.agents:
        out.append((agent_topic(a.agent), "agent", msgspec.json.encode(_rounded(a))))
    if frame.margin is not None:
        out.append((MARGIN_TOPIC, "margin", msgspec.json.encode(frame.margin)))
    return out


def _rounded(a: AgentPlot) -> AgentPlot:
    """Plot values to 4 decimals (1e-4 deg, mN, µs): shorter JSON, and it packs better."""
    fields = {f: round(v, 4) for f in a.__struct_fields__ if isinstance(v := getattr(a, f), float) and math.isfinite(v)}
    return msgspec.structs.replace(a, **fields)


def json_schema_of(kind: str) -> tuple[str, bytes]:
    """(schema name, JSON Schema bytes) of a JSON kind (``agent`` / ``margin``)."""
    from gcs.recorder.schema import json_schema_for

    typ = {"agent": AgentPlot, "margin": MarginPlot}[kind]
    return f"fpr.live.{typ.__name__}", json_schema_for(typ)
