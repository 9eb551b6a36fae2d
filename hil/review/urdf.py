"""The crane as a URDF, generated from the rig file: one geometry for Foxglove's URDF layer and rerun's loader.

    python -m hil.review.urdf [--rig hil/params/reference_rig.toml] --out crane.urdf

Frames (docs/conventions.md, "Frames"): the root link ``platform`` is the frame of ``viz/platform``'s
FrameTransform (world -> platform). The crane works in the platform's x-z plane (x1 -> x, x2 -> z), so
an angle measured from x toward z turns about -y. Links and joints:

* ``platform`` -(fixed, at ``geometry.base_offset_m``)-> ``crane_base`` (joint 1's axis);
* ``q1`` revolute about -y -> ``link1`` (inner boom, along its x, length L1);
* ``q2`` revolute about +y at x = L1 -> ``link2`` (outer boom: link 2 points at q1 - q2);
* ``q3`` prismatic along x -> ``telescope`` (its frame slides with the extension; the tool point P is
  at x = L2 in it);
* ``payload_swing`` revolute about -y at P -> ``pendulum`` (x along the rope, toward the payload),
  ``payload_fixed`` at x = Lc -> ``payload`` (the payload's centre of mass C).

q4 is the payload's absolute angle from the gravity vertical (not from the boom), so the URDF's
``payload_swing`` is `swing_joint_rad`: q4 - pi/2 - phi - (q1 - q2), with phi = -pitch the deck's turn.

`CraneTransforms` turns a plant state into the link frames a viewer moves the URDF by (foxglove.FrameTransforms,
what robot_state_publisher would send): the live bridge, `hil run`'s recorder and `hil sim`'s recording all
write ``viz/crane_tf`` with it; `CraneTfPairing` gives each decimated plant/state the deck pitch of its period.
"""
from __future__ import annotations

import argparse
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

URDF_ATTACHMENT = "crane.urdf"  # the MCAP attachment `hil run`'s recorder writes (media type application/xml)
SHIPPED = Path(__file__).resolve().parents[2] / "deploy" / "foxglove" / "heave-hil-crane.urdf"  # the reference rig's
JOINTS = ("q1", "q2", "q3", "payload_swing")  # the moving joints, in the order `joint_positions` gives them
_MINUS_Y, _PLUS_Y, _X = "0 -1 0", "0 1 0", "1 0 0"
_ORANGE, _GREY, _BLUE = "0.95 0.6 0.1 1", "0.47 0.51 0.55 1", "0.2 0.5 0.9 1"
SWING_LIMIT_RAD = math.pi  # the pendulum may turn all the way round in the URDF (a revolute with limits)


def swing_joint_rad(q: tuple[float, float, float, float], deck_angle_rad: float = 0.0) -> float:
    """The URDF's payload_swing angle: q4 (absolute, from the gravity vertical in W) as the rope's
    angle from the telescope's x axis, wrapped to [-pi, pi)."""
    q1, q2, _q3, q4 = q
    angle = q4 - math.pi / 2 - deck_angle_rad - (q1 - q2)
    return (angle + math.pi) % (2 * math.pi) - math.pi


def joint_positions(q: tuple[float, float, float, float], deck_angle_rad: float = 0.0) -> tuple[float, ...]:
    """q1, q2, q3 and payload_swing, the URDF's joint values of a plant state (rad, rad, m, rad); floats, or
    numpy arrays of samples (q as four columns)."""
    return (q[0], q[1], q[2], swing_joint_rad(q, deck_angle_rad))


def _num(value: float) -> str:
    return repr(float(value))  # the shortest text that reads back as the same double: the kinematics stay exact


def _link(robot: ET.Element, name: str, box: tuple[float, float, float] | None = None, *, at_x_m: float = 0.0,
          color: str = _ORANGE, sphere_m: float | None = None) -> None:
    link = ET.SubElement(robot, "link", name=name)
    if box is None and sphere_m is None:
        return
    visual = ET.SubElement(link, "visual")
    ET.SubElement(visual, "origin", xyz=f"{at_x_m:.6g} 0 0", rpy="0 0 0")
    geometry = ET.SubElement(visual, "geometry")
    if sphere_m is not None:
        ET.SubElement(geometry, "sphere", radius=f"{sphere_m:.6g}")
    else:
        ET.SubElement(geometry, "box", size=" ".join(f"{v:.6g}" for v in box))
    material = ET.SubElement(visual, "material", name=f"{name}_color")
    ET.SubElement(material, "color", rgba=color)


def _joint(robot: ET.Element, name: str, kind: str, parent: str, child: str, xyz: tuple[float, float, float],
           axis: str | None = None, limits: tuple[float, float] | None = None) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    ET.SubElement(joint, "origin", xyz=" ".join(_num(v) for v in xyz), rpy="0 0 0")
    if axis is not None:
        ET.SubElement(joint, "axis", xyz=axis)
    if limits is not None:
        ET.SubElement(joint, "limit", lower=_num(limits[0]), upper=_num(limits[1]), effort="1e6", velocity="10")


def crane_urdf(rig) -> str:
    """The URDF (XML text) of a `hil.plant.params.Rig`."""
    g, payload = rig.geometry, rig.payload
    l1, l2, lc = g.link1_length_m, g.link2_length_m, payload.com_distance_m
    r0x, r0z = g.base_offset_m
    robot = ET.Element("robot", name="heave_hil_crane")
    _link(robot, "platform", (1.8, 1.2, 0.06), at_x_m=0.5, color=_GREY)
    _link(robot, "crane_base")
    _link(robot, "link1", (l1, 0.08, 0.08), at_x_m=l1 / 2)
    _link(robot, "link2", (l2, 0.07, 0.07), at_x_m=l2 / 2)
    _link(robot, "telescope", (max(g.q_max[2], 0.05), 0.05, 0.05), at_x_m=l2 - max(g.q_max[2], 0.05) / 2)
    _link(robot, "pendulum", (lc, 0.01, 0.01), at_x_m=lc / 2, color=_GREY)
    _link(robot, "payload", sphere_m=0.06, color=_BLUE)
    _joint(robot, "base", "fixed", "platform", "crane_base", (r0x, 0.0, r0z))
    _joint(robot, "q1", "revolute", "crane_base", "link1", (0.0, 0.0, 0.0), _MINUS_Y, (g.q_min[0], g.q_max[0]))
    _joint(robot, "q2", "revolute", "link1", "link2", (l1, 0.0, 0.0), _PLUS_Y, (g.q_min[1], g.q_max[1]))
    _joint(robot, "q3", "prismatic", "link2", "telescope", (0.0, 0.0, 0.0), _X, (g.q_min[2], g.q_max[2]))
    _joint(robot, "payload_swing", "revolute", "telescope", "pendulum", (l2, 0.0, 0.0), _MINUS_Y,
           (-SWING_LIMIT_RAD, SWING_LIMIT_RAD))
    _joint(robot, "payload_fixed", "fixed", "pendulum", "payload", (lc, 0.0, 0.0))
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


@dataclass(frozen=True)
class JointFrame:
    """One URDF joint as a viewer's frame transform: the child link's pose in the parent link's frame."""

    parent: str
    child: str
    translation_m: tuple[float, float, float]
    rotation_xyzw: tuple[float, float, float, float]


class UrdfFrames:
    """A URDF's joints read back from its XML, turned into frame transforms for joint values (what
    robot_state_publisher does): so a viewer draws the links where the file says they are."""

    def __init__(self, urdf: str) -> None:
        robot = ET.fromstring(urdf)
        self.joints = []  # (name, type, parent, child, origin xyz, unit axis)
        for j in robot.iter("joint"):
            origin = j.find("origin")
            if origin is not None and origin.get("rpy", "0 0 0").split() != ["0", "0", "0"]:
                raise ValueError(f"joint {j.get('name')!r}: an rpy origin is not supported here")
            xyz = tuple(float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split())
            axis_el = j.find("axis")
            axis = tuple(float(v) for v in (axis_el.get("xyz") if axis_el is not None else "1 0 0").split())
            norm = math.sqrt(sum(a * a for a in axis))
            self.joints.append((j.get("name"), j.get("type"), j.find("parent").get("link"), j.find("child").get("link"),
                                xyz, tuple(a / norm for a in axis)))

    def frames(self, values: dict[str, float]) -> list[JointFrame]:
        """Every joint's transform for ``values`` (joint name -> rad or m; fixed joints need none)."""
        out = []
        for name, kind, parent, child, xyz, axis in self.joints:
            value = 0.0 if kind == "fixed" else values[name]
            translation, rotation = xyz, (0.0, 0.0, 0.0, 1.0)
            if kind == "prismatic":
                translation = tuple(o + a * value for o, a in zip(xyz, axis))
            elif kind in ("revolute", "continuous"):
                s = math.sin(value / 2)
                rotation = (axis[0] * s, axis[1] * s, axis[2] * s, math.cos(value / 2))
            out.append(JointFrame(parent, child, translation, rotation))
        return out


class CraneTransforms:
    """A URDF's link frames for a plant state, encoded as foxglove.FrameTransforms (one transform per joint)."""

    attachment_name = URDF_ATTACHMENT  # a recording carries the URDF under this name

    def __init__(self, urdf: str) -> None:
        self.urdf = urdf
        self.frames = UrdfFrames(urdf)

    def joint_frames(self, q: tuple[float, float, float, float], deck_angle_rad: float) -> list[JointFrame]:
        return self.frames.frames(dict(zip(JOINTS, joint_positions(tuple(q), deck_angle_rad))))

    def payload(self, stamp_ns: int, q: tuple[float, float, float, float], deck_angle_rad: float) -> bytes:
        """The FrameTransforms message of plant state ``q`` on a deck turned by ``deck_angle_rad`` (phi = -pitch),
        every transform stamped ``stamp_ns`` (a viewer looks the links up at that time)."""
        from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

        out = FrameTransforms()
        seconds, nanos = divmod(int(stamp_ns), 1_000_000_000)
        for frame in self.joint_frames(q, deck_angle_rad):
            tf = out.transforms.add(parent_frame_id=frame.parent, child_frame_id=frame.child)
            tf.timestamp.seconds, tf.timestamp.nanos = seconds, nanos
            tf.translation.x, tf.translation.y, tf.translation.z = frame.translation_m
            tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = frame.rotation_xyzw
        return out.SerializeToString()


@dataclass(frozen=True)
class PendingTf:
    """A decimated plant/state waiting for its period's deck pitch, with the times its record has."""

    period: int
    q: tuple[float, float, float, float]
    log_time_ns: int
    publish_time_ns: int
    seq: int


class CraneTfPairing:
    """Pairs each decimated plant/state with the platform/state of its period (the pitch the plant turned its
    deck by: both carry header.t of that period), whichever arrives first. A period whose platform/state is not
    in when a later one is (skipped, as the plant then holds the last one; or still to be recovered after a link
    cut) takes the newest earlier pitch. Pure: payloads in, each completed `PendingTf` with its deck angle
    phi = -pitch out."""

    HISTORY = 2000  # platform periods kept: 10 s at 200 Hz, what the publishers' caches let a recovery refill

    def __init__(self, dt_s: float, every: int) -> None:
        self.dt_s, self.every = dt_s, every
        self.deck_rad: dict[int, float] = {}  # period -> phi, in arrival order (the oldest go first)
        self.newest = -1  # the newest platform period seen
        self.waiting: dict[int, PendingTf] = {}

    def period(self, t_s: float) -> int:
        return int(round(t_s / self.dt_s))

    def _held(self, k: int) -> float:
        """The deck angle of period k: its own platform/state's, else the newest earlier one's (level if none)."""
        phi = self.deck_rad.get(k)
        if phi is None:
            earlier = [p for p in self.deck_rad if p < k]  # rare: only for a period without its platform/state
            phi = self.deck_rad[max(earlier)] if earlier else 0.0
        return phi

    def platform(self, payload: bytes) -> list[tuple[PendingTf, float]]:
        """A platform/state arrived: the plant states it completes."""
        from hil.messages import PlatformState

        msg = PlatformState.FromString(payload)
        rpy = msg.orientation_rpy
        phi = -rpy[1] if len(rpy) == 3 else 0.0  # level without a pose, as the plant takes it
        if not (math.isfinite(msg.header.t) and math.isfinite(phi)):
            return []  # what the plant refuses (codec.platform_in) turns no deck here either
        k = self.period(msg.header.t)
        self.deck_rad[k] = phi
        if len(self.deck_rad) > self.HISTORY:
            del self.deck_rad[next(iter(self.deck_rad))]
        self.newest = max(self.newest, k)
        if not self.waiting:
            return []
        done = [w for w in self.waiting.values() if w.period <= k]  # later ones: theirs is still to come
        for w in done:
            del self.waiting[w.period]
        return [(w, self._held(w.period)) for w in done]

    def plant(self, t_s: float, payload: bytes, log_time_ns: int, publish_time_ns: int) -> list[tuple[PendingTf, float]]:
        """A plant/state of session time ``t_s`` (its header.t) arrived; only every `every`-th period makes frames
        (the payload is decoded for those only)."""
        from hil.messages import PlantState

        if not math.isfinite(t_s):
            return []
        k = self.period(t_s)
        if k % self.every:
            return []
        msg = PlantState.FromString(payload)
        if len(msg.q) != 4 or not all(math.isfinite(v) for v in msg.q):
            return []  # no crane to draw
        pending = PendingTf(k, tuple(msg.q), log_time_ns, publish_time_ns, msg.header.seq)
        if k <= self.newest:  # its own platform/state is in, or a later one is
            return [(pending, self._held(k))]
        self.waiting[k] = pending
        return []

    def drain(self) -> list[tuple[PendingTf, float]]:
        """At the end: what still waits, at the newest earlier pitch."""
        out = [(w, self._held(w.period)) for w in self.waiting.values()]
        self.waiting.clear()
        return out


def crane_urdf_of_config(rig: dict) -> str:
    """The URDF of a recording's resolved rig (its ``config["rig"]`` table, plain values)."""
    from types import SimpleNamespace

    g, payload = rig["geometry"], rig["payload"]
    geometry = SimpleNamespace(link1_length_m=g["link1_length_m"], link2_length_m=g["link2_length_m"],
                               q_min=tuple(g["q_min"]), q_max=tuple(g["q_max"]), base_offset_m=tuple(g["base_offset_m"]))
    return crane_urdf(SimpleNamespace(geometry=geometry, payload=SimpleNamespace(com_distance_m=payload["com_distance_m"])))


def main(argv: list[str] | None = None) -> int:
    from hil.plant.params import REFERENCE_RIG_FILE, load_rig

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rig", default=str(REFERENCE_RIG_FILE), help="rig file (default: the reference rig)")
    p.add_argument("--out", default=None, help="file to write (default: stdout)")
    args = p.parse_args(argv)
    text = crane_urdf(load_rig(args.rig))
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
    else:
        print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
