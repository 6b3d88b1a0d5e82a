"""The live view's scene is the robot model's: leg tips on the IGM's quadrotors,
frames that compose to the same points, ζ colours (gcs.live.scene, gcs.live.view)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from onboard.messages import AgentInfo, SimTruth, Teleop
from onboard.model import load_robot, make_q
from onboard.model.geometry import igm
from onboard.model.rotations import euler_zyx_to_quat, quat_to_rot

from gcs.live.foxglove_msgs import encode_frame, frame_transforms, scene_update
from gcs.live.scene import quat_aligning, robot_scene, zeta_color
from gcs.live.view import RobotView, capacity_margins_fn

ROOT = Path(__file__).resolve().parents[2]
TOL = 1e-9  # m: the scene is the model's arithmetic, not an approximation of it
#: m: what goes on the wire is rounded to 2^-16 (15 µm; gcs.live.foxglove_msgs)
WIRE_TOL = 1e-4


def decoder(schema):
    """A protobuf message class from a Foxglove schema (FileDescriptorSet), as a client builds it."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(bytes(schema.data))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def _q_of(p, seed: int):
    rng = np.random.default_rng(seed)
    quat = euler_zyx_to_quat(*rng.uniform(-0.35, 0.35, 2), rng.uniform(-math.pi, math.pi))
    return make_q(rng.uniform(-2, 2, 3), quat, rng.uniform(0.3, 1.3, p.n))


def _frames(tf_msg) -> dict[str, tuple[str, np.ndarray]]:
    """child -> (parent, 4x4) of a decoded foxglove.FrameTransforms."""
    out = {}
    for t in tf_msg.transforms:
        r = t.rotation
        T = np.eye(4)
        T[:3, :3] = quat_to_rot([r.w, r.x, r.y, r.z])
        T[:3, 3] = [t.translation.x, t.translation.y, t.translation.z]
        out[t.child_frame_id] = (t.parent_frame_id, T)
    return out


def _in_world(frames: dict, child: str) -> np.ndarray:
    T = np.eye(4)
    while child != "world":
        parent, M = frames[child]
        T = M @ T
        child = parent
    return T


def cylinder_ends(c) -> tuple[np.ndarray, np.ndarray]:
    """Both ends of a decoded foxglove.CylinderPrimitive (height along its local z)."""
    o = c.pose.orientation
    R = quat_to_rot([o.w, o.x, o.y, o.z])
    mid = np.array([c.pose.position.x, c.pose.position.y, c.pose.position.z])
    half = R[:, 2] * c.size.z / 2
    return mid - half, mid + half


@pytest.mark.parametrize("robot", ["robot.yaml", "robot-4legs.yaml", "robot-6legs.yaml"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_leg_tips_land_on_the_igm_quadrotors(robot, seed):
    p = load_robot(ROOT / "config" / robot)
    q = _q_of(p, seed)
    sc = robot_scene(p, q)
    np.testing.assert_allclose(sc.tips, igm(p, q), atol=TOL)
    np.testing.assert_allclose(sc.quad_pos, igm(p, q), atol=TOL)  # no measured poses: drawn at the IGM
    # the legs are l long and start at the platform joints, radius r from P
    assert np.linalg.norm(sc.tips - sc.joints, axis=1) == pytest.approx([p.l] * p.n, abs=TOL)
    assert np.linalg.norm(sc.joints - q[:3], axis=1) == pytest.approx([p.r] * p.n, abs=TOL)


@pytest.mark.parametrize("seed", [3, 4])
def test_encoded_scene_and_frames_put_the_legs_on_the_igm(seed):
    """Through the Foxglove messages (protobuf, decoded as a client does): each leg
    cylinder spans A_i .. B_i = IGM p_i, and the frame chain world -> platform ->
    leg_i maps the leg's tip (l along x of F_li, thesis 2.8) onto the IGM too."""
    from foxglove.messages import FrameTransforms, SceneUpdate

    p = load_robot(ROOT / "config" / "robot.yaml")
    q = _q_of(p, seed)
    view = RobotView(p, scene_hz=10)
    frame = view.ingest(SimTruth(t_s=1.0, q=q.tolist(), nu=[0.0] * (6 + p.n), thrust_n=[10.0] * p.n), 0)
    assert frame is not None
    scene = decoder(SceneUpdate.get_schema()).FromString(scene_update(frame).encode())
    legs = next(e for e in scene.entities if e.id == "truth/legs")
    tips = igm(p, q)
    assert len(legs.cylinders) == p.n
    for i, c in enumerate(legs.cylinders):
        a, b = cylinder_ends(c)
        ends = sorted([a, b], key=lambda x: np.linalg.norm(x - tips[i]))
        np.testing.assert_allclose(ends[0], tips[i], atol=WIRE_TOL)
        assert np.linalg.norm(ends[1] - q[:3]) == pytest.approx(p.r, abs=WIRE_TOL)
    tf = _frames(decoder(FrameTransforms.get_schema()).FromString(frame_transforms(frame).encode()))
    for i in range(p.n):
        tip = _in_world(tf, f"truth/leg{i}") @ np.array([p.l, 0.0, 0.0, 1.0])
        np.testing.assert_allclose(tip[:3], tips[i], atol=WIRE_TOL)
        cam = _in_world(tf, f"truth/camera{i}")  # quad -> camera (Table D.1): 10 cm or so from the quad
        assert 0.05 < np.linalg.norm(cam[:3, 3] - tips[i]) < 0.2
    assert "truth/marker" in tf
    arrows = next(e for e in scene.entities if e.id == "truth/thrust").arrows
    assert len(arrows) == p.n  # 10 N each: 0.2 m along body +z (level quads)
    assert arrows[0].shaft_length + arrows[0].head_length == pytest.approx(0.2)


def test_estimate_ghost_follows_the_agents_and_plots_pair_estimate_with_truth():
    p = load_robot(ROOT / "config" / "robot.yaml")
    q = make_q([0.5, -0.2, 1.2], euler_zyx_to_quat(0.05, -0.03, 0.4), np.radians([44.0, 47.0, 50.0]))
    view = RobotView(p, scene_hz=5, margin_fn=capacity_margins_fn(p))
    assert view.ingest(SimTruth(t_s=0.0, q=q.tolist(), nu=[0.0] * 9), 0) is not None
    est = np.radians([45.0, 46.0, 51.0])
    for i in range(3):
        assert view.ingest(AgentInfo(agent=i, theta_rad=float(est[i]), v_fp_mps=(0.0, 0.0, 0.0),
                                     platform_rp_rad=(0.06, -0.03), thrust_n=9.0), 10 + i) is None  # throttled
    view.ingest(Teleop(theta_rad=[0.8, 0.8, 0.8]), 20)
    frame = view.ingest(AgentInfo(agent=9, theta_rad=0.5, v_fp_mps=(0.0, 0.0, 0.0)), 300_000_000)
    assert frame is None and view.misfits == 1  # agent 9 of a 3-leg robot: ignored, counted
    frame = view.ingest(SimTruth(t_s=0.3, q=q.tolist(), nu=[0.0] * 9), 300_000_000)
    assert [s.name for s in frame.scenes] == ["truth", "estimate"]
    ghost = frame.scenes[1]
    np.testing.assert_allclose(ghost.tips, igm(p, np.concatenate([q[:3], euler_zyx_to_quat(0.06, -0.03, 0.4), est])),
                               atol=1e-9)
    a1 = frame.agents[1]
    assert a1.theta_est_deg == pytest.approx(46.0) and a1.theta_true_deg == pytest.approx(47.0)
    assert a1.theta_err_deg == pytest.approx(-1.0)
    assert a1.roll_err_deg == pytest.approx(math.degrees(0.01), abs=1e-9)
    assert a1.theta_ref_deg == pytest.approx(math.degrees(0.8)) and a1.thrust_cmd_n == 9.0
    assert frame.margin is not None and frame.margin.source == "truth"
    assert frame.margin.zeta_n == pytest.approx(capacity_margins_fn(p)(q)[0])
    assert frame.scenes[0].color == zeta_color(frame.margin.zeta_n, 6.0)
    kinds = [k for _, k, _ in encode_frame(frame)]
    assert kinds == ["scene", "tf", "agent", "agent", "agent", "margin"]


def test_zeta_colours_and_alignment():
    assert zeta_color(math.nan, 6.0)[:3] == (0.55, 0.55, 0.55)
    assert zeta_color(-2.8, 6.0) == zeta_color(5.9, 6.0) != zeta_color(6.1, 6.0) != zeta_color(12.1, 6.0)
    for v in ([0, 0, 1], [0, 0, -1], [1, 2, 3], [-1, 0, 0]):
        R = quat_to_rot(quat_aligning([0, 0, 1], v))
        np.testing.assert_allclose(R[:, 2], np.asarray(v) / np.linalg.norm(v), atol=1e-12)


def test_fixed_frames_once_a_second():
    """The marker and camera mountings (Table D.1) go with the first frame and once a
    second; the moving frames with every frame."""
    p = load_robot(ROOT / "config" / "robot.yaml")
    q = _q_of(p, 5)
    view = RobotView(p, scene_hz=10)
    truth = SimTruth(t_s=0.0, q=q.tolist(), nu=[0.0] * 9)
    from foxglove.messages import FrameTransforms

    cls = decoder(FrameTransforms.get_schema())
    kids = []
    for k in range(12):
        f = view.ingest(truth, k * 100_000_000)
        kids.append({t.child_frame_id for t in cls.FromString(frame_transforms(f).encode()).transforms})
    with_cams = [k for k, c in enumerate(kids) if "truth/camera0" in c]
    assert with_cams == [0, 10]
    assert all({"truth/platform", "truth/leg2", "truth/quad1"} <= c for c in kids)


def test_the_ghost_attitude_ignores_a_stale_agent():
    """The estimate's roll/pitch is the mean over agents with a valid ζ_i (a stale
    marker/EKF estimate, ``valid: false``, is what peers ignore too)."""
    p = load_robot(ROOT / "config" / "robot.yaml")
    view = RobotView(p, scene_hz=10)
    for i, (rp, valid) in enumerate((((0.05, -0.02), True), ((0.05, -0.02), True), ((0.4, 0.3), False))):
        frame = view.ingest(AgentInfo(agent=i, theta_rad=0.8, v_fp_mps=(0.0, 0.0, 0.0), platform_rp_rad=rp,
                                      valid=valid), i * 200_000_000)
    ghost = frame.scenes[0]
    assert ghost.name == "estimate"
    np.testing.assert_allclose(ghost.platform_quat, euler_zyx_to_quat(0.05, -0.02, 0.0), atol=1e-12)
    assert frame.agents[2].valid is False and frame.margin is None  # no margin function given
