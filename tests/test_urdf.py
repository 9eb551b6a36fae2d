"""The crane's URDF (hil.review.urdf): its forward kinematics, composed here from the XML alone, put the tool
point and the payload where the plant's ground truth and the controller's kinematics put them."""
from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from crane_controller.kinematics import tool_point
from crane_controller.model import CraneGeometry, RevoluteCylinderMount
from hil.plant import dynamics as dyn
from hil.plant.model import PlantParams, PlantState, truth
from hil.plant.params import REFERENCE_RIG_FILE, load_rig
from hil.review.urdf import JOINTS, crane_urdf, joint_positions

RIG = load_rig(REFERENCE_RIG_FILE)
PARAMS = PlantParams(RIG).packed()
_G = RIG.geometry
GEOMETRY = CraneGeometry(_G.link1_length_m, _G.link2_length_m, tuple(_G.q_min), tuple(_G.q_max),
                         *(RevoluteCylinderMount(m.a_m, m.b_m, m.phi_rad) for m in (_G.cylinder1, _G.cylinder2)))


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis / np.linalg.norm(axis)
    c, s, C = math.cos(angle), math.sin(angle), 1 - math.cos(angle)
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    return _rotation(np.array([0, 0, 1.0]), y) @ _rotation(np.array([0, 1.0, 0]), p) @ _rotation(np.array([1.0, 0, 0]), r)


def link_poses(urdf: str, values: dict[str, float]) -> dict[str, np.ndarray]:
    """Every link's 4x4 pose in the root link's frame, by URDF's rules (origin, then the joint's motion)."""
    robot = ET.fromstring(urdf)
    joints = {j.find("child").get("link"): j for j in robot.iter("joint")}
    root = ({link.get("name") for link in robot.iter("link")} - set(joints)).pop()
    poses = {root: np.eye(4)}

    def pose(link: str) -> np.ndarray:
        if link not in poses:
            j = joints[link]
            origin = j.find("origin")
            local = np.eye(4)
            local[:3, :3] = _rpy(*map(float, origin.get("rpy", "0 0 0").split()))
            local[:3, 3] = list(map(float, origin.get("xyz", "0 0 0").split()))
            motion = np.eye(4)
            if j.get("type") != "fixed":
                axis = np.array(list(map(float, j.find("axis").get("xyz").split())))
                value = values[j.get("name")]
                if j.get("type") == "prismatic":
                    motion[:3, 3] = axis / np.linalg.norm(axis) * value
                else:
                    motion[:3, :3] = _rotation(axis, value)
            poses[link] = pose(j.find("parent").get("link")) @ local @ motion
        return poses[link]

    for link in joints:
        pose(link)
    return poses


URDF = crane_urdf(RIG)
r0 = np.array(_G.base_offset_m)


@settings(max_examples=60, deadline=None)
@given(q1=st.floats(_G.q_min[0], _G.q_max[0]), q2=st.floats(_G.q_min[1], _G.q_max[1]),
       q3=st.floats(_G.q_min[2], _G.q_max[2]), q4=st.floats(-1.2, 1.2), phi=st.floats(-0.1, 0.1),
       heave=st.floats(-0.3, 0.3))
def test_urdf_forward_kinematics_is_the_plants(q1, q2, q3, q4, phi, heave):
    q = (q1, q2, q3, q4)
    poses = link_poses(URDF, dict(zip(JOINTS, joint_positions(q, phi))))
    tool_xz = (poses["pendulum"][:3, 3])[[0, 2]]  # the swing joint sits at the tool point P
    payload_xz = (poses["payload"][:3, 3])[[0, 2]]
    assert np.allclose(tool_xz - r0, tool_point(GEOMETRY, q1, q2, q3), atol=1e-12)  # the controller's eqs. (2)-(3)
    x = np.zeros(dyn.N_STATE)
    x[dyn.Q:dyn.Q + 4] = q
    t = truth(PARAMS, PlantState(0.0, x), heave, phi)
    assert np.allclose(tool_xz - r0, t.tool_local, atol=1e-12)
    c, s = math.cos(phi), math.sin(phi)
    turn = np.array([[c, -s], [s, c]])  # the deck's turn, W <- platform (docs/conventions.md)
    to_world = lambda p: turn @ p - r0 + np.array([0.0, heave])  # noqa: E731 (W: joint 1 at the neutral pose)
    assert np.allclose(to_world(tool_xz), t.tool_global, atol=1e-12)
    assert np.allclose(to_world(payload_xz), t.payload_global, atol=1e-12)
    assert all(abs(p[1, 3]) < 1e-12 for p in poses.values())  # the crane stays in the platform's x-z plane


def test_urdf_names_every_joint_with_its_limits_from_the_rig():
    robot = ET.fromstring(URDF)
    joints = {j.get("name"): j for j in robot.iter("joint")}
    assert {"q1", "q2", "q3", "payload_swing"} <= set(joints)
    assert joints["q3"].get("type") == "prismatic"
    for i, name in enumerate(("q1", "q2", "q3")):
        limit = joints[name].find("limit")
        assert float(limit.get("lower")) == _G.q_min[i] and float(limit.get("upper")) == _G.q_max[i]
    lengths = load_rig(REFERENCE_RIG_FILE, {"geometry": {"link2_length_m": 0.63}})
    assert 'xyz="0.63 0.0 0.0"' in crane_urdf(lengths)  # the file follows the rig


def test_the_shipped_urdf_is_the_reference_rigs():
    from hil.review.urdf import SHIPPED

    assert SHIPPED.read_text() == URDF, "regenerate: python -m hil.review.urdf --out deploy/foxglove/heave-hil-crane.urdf"


def _pose(frame) -> np.ndarray:
    x, y, z, w = frame.rotation_xyzw
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = frame.translation_m
    return m


@settings(max_examples=30, deadline=None)
@given(q=st.tuples(st.floats(0.35, 1.9), st.floats(0.0, 2.0), st.floats(0.0, 0.5), st.floats(-1.2, 1.2)),
       phi=st.floats(-0.1, 0.1))
def test_the_viewers_frame_transforms_put_every_link_where_the_urdf_does(q, phi):
    from hil.review.urdf import UrdfFrames

    values = dict(zip(JOINTS, joint_positions(q, phi)))
    expected = link_poses(URDF, values)
    poses = {"platform": np.eye(4)}
    for frame in UrdfFrames(URDF).frames(values):  # parents come first in the file
        poses[frame.child] = poses[frame.parent] @ _pose(frame)
    assert poses.keys() == expected.keys()
    for link, pose in expected.items():
        assert np.allclose(poses[link], pose, atol=1e-12), link


def test_a_recordings_config_gives_the_same_urdf_as_its_rig():
    from hil.review.urdf import crane_urdf_of_config
    from hil.scenario.build import build
    from hil.scenario.schema import load_scenario
    from hil.sim.session import resolved_config

    setup = build(load_scenario("paper-c", ["plant.rig.geometry.link2_length_m=0.63"]))
    config = json.loads(json.dumps(resolved_config(setup)))  # as the MCAP metadata holds it
    assert crane_urdf_of_config(config["plant_truth"]["rig"]) == crane_urdf(setup.plant.rig)
    assert crane_urdf_of_config(config["rig"]) == URDF


@settings(max_examples=40, deadline=None)
@given(q=st.tuples(st.floats(_G.q_min[0], _G.q_max[0]), st.floats(_G.q_min[1], _G.q_max[1]),
                   st.floats(_G.q_min[2], _G.q_max[2]), st.floats(-1.2, 1.2)), phi=st.floats(-0.1, 0.1))
def test_the_scene_on_viz_crane_draws_the_urdfs_joints(q, phi):
    """viz/crane's hand-built line strip (joint 1, joint 2, tool point, payload) lies on the URDF's joints:
    joint 1 at r0 = geometry.base_offset_m from the platform's centre, the rope turned by the deck."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    from hil.messages.codec import crane_geometry, crane_scene

    assert r0[0] != 0.0 or r0[1] != 0.0  # the reference rig's joint 1 is off the centre: the check has teeth
    scene = SceneUpdate.FromString(crane_scene(0, q, *crane_geometry(RIG), deck_angle_rad=phi))
    entity = scene.entities[0]
    assert entity.frame_id == "platform"
    drawn = np.array([[p.x, p.y, p.z] for p in entity.lines[0].points])
    poses = link_poses(URDF, dict(zip(JOINTS, joint_positions(q, phi))))
    urdf = np.array([poses[link][:3, 3] for link in ("link1", "link2", "pendulum", "payload")])
    assert np.allclose(urdf[0], [r0[0], 0.0, r0[1]], atol=0)  # joint 1's origin, exactly r0
    assert np.allclose(drawn, urdf, atol=1e-12)
    sphere = entity.spheres[0].pose.position
    assert np.allclose([sphere.x, sphere.y, sphere.z], urdf[3], atol=1e-12)
    from hil.review.rrd import crane_points  # the .rrd's (and the live rerun viewer's) drawing, n samples at once

    assert np.allclose(crane_points(np.array([q]), *crane_geometry(RIG), np.array([phi]))[0], urdf, atol=1e-12)


def test_the_recorders_pairing_gives_each_plant_state_its_periods_pitch():
    """CraneTfPairing (the recorder's): a plant/state waits for its period's platform/state whatever the arrival
    order, takes the newest earlier pitch when its own never came (as the plant holds it), and only every
    10th period makes frames."""
    from hil.messages import PlantState, PlatformState
    from hil.review.urdf import CraneTfPairing

    dt = 0.005

    def platform(k: int, pitch: float) -> bytes:
        msg = PlatformState(orientation_rpy=[0.0, pitch, 0.0])
        msg.header.t = k * dt
        return msg.SerializeToString()

    def plant(k: int) -> tuple[float, bytes, int, int]:
        msg = PlantState(q=[0.1 * k, 0.0, 0.0, 0.0])
        msg.header.t, msg.header.seq = k * dt, k
        return k * dt, msg.SerializeToString(), 1000 + k, 2000 + k

    pairing = CraneTfPairing(dt, 10)
    assert pairing.plant(*plant(3)) == []  # not a decimated period
    assert pairing.plant(*plant(10)) == []  # its platform/state is still to come: it waits
    assert pairing.platform(platform(9, 0.5)) == []  # an earlier one does not complete it
    [(done, phi)] = pairing.platform(platform(10, 0.2))
    assert (done.seq, done.q[0], done.log_time_ns, done.publish_time_ns, phi) == (10, 1.0, 1010, 2010, -0.2)
    [(done, phi)] = pairing.plant(*plant(10 + 10)) or pairing.platform(platform(20, 0.3))
    assert (done.seq, phi) == (20, -0.3)
    assert pairing.platform(platform(21, 0.4)) == []
    [(done, phi)] = pairing.plant(*plant(30)) or pairing.platform(platform(31, 0.6))  # 30 never came: 21's held
    assert (done.seq, phi) == (30, -0.4)
    assert pairing.plant(*plant(40)) == []
    [(done, phi)] = pairing.drain()
    assert (done.seq, phi) == (40, -0.6)
