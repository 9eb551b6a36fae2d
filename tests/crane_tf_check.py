"""What a recording's viz/crane_tf must hold, read with the independent mcap reader: for every decimated
plant/state, one foxglove.FrameTransforms (same MCAP sequence and log time) whose transforms, composed from
the root link, put every link where the recording's own URDF attachment does for the recorded truth (q, and
the deck pitch of the platform/state of the same period). The URDF's poses come from its XML alone
(tests/test_urdf.py's link_poses), not from the code that wrote the frames."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from mcap.reader import make_reader
from test_urdf import link_poses

from hil.messages import PlantState, PlatformState
from hil.review.urdf import JOINTS, URDF_ATTACHMENT, joint_positions
from hil.transport.keys import VIZ_DECIMATION


def _pose(translation, rotation) -> np.ndarray:
    x, y, z, w = rotation.x, rotation.y, rotation.z, rotation.w
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = translation.x, translation.y, translation.z
    return m


def check_crane_tf(path: Path, session: str = "local", dt_s: float = 0.005) -> int:
    """Assert the above for the MCAP at ``path``; the number of frames messages checked."""
    prefix = f"hil/{session}"
    states: dict[int, tuple] = {}  # MCAP sequence -> (log time, q, period)
    pitch: dict[int, float] = {}  # period -> recorded pitch
    frames: list[tuple[int, int, FrameTransforms]] = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(topics=[f"{prefix}/plant/state", f"{prefix}/platform/state",
                                                                      f"{prefix}/viz/crane_tf"]):
            if channel.topic.endswith("/plant/state"):
                st = PlantState.FromString(message.data)
                states[message.sequence] = (message.log_time, tuple(st.q), int(round(st.header.t / dt_s)))
            elif channel.topic.endswith("/platform/state"):
                ps = PlatformState.FromString(message.data)
                pitch[int(round(ps.header.t / dt_s))] = ps.orientation_rpy[1] if len(ps.orientation_rpy) == 3 else 0.0
            else:
                assert channel.message_encoding == "protobuf" and _schema.name == "foxglove.FrameTransforms"
                frames.append((message.sequence, message.log_time, FrameTransforms.FromString(message.data)))
        f.seek(0)
        attachments = {a.name: a.data.decode() for a in make_reader(f).iter_attachments()}
    urdf = attachments[URDF_ATTACHMENT]
    decimated = sorted(seq for seq, (_, _, k) in states.items() if k % VIZ_DECIMATION == 0)
    assert sorted(seq for seq, _, _ in frames) == decimated, "one frames message per decimated plant/state"
    for seq, log_time, msg in frames:
        state_log, q, k = states[seq]
        assert log_time == state_log, f"seq {seq}: viz/crane_tf is logged at its plant/state's time"
        expected = link_poses(urdf, dict(zip(JOINTS, joint_positions(q, -pitch[k]))))
        poses = {"platform": np.eye(4)}
        for tf in msg.transforms:  # the URDF's joints in file order: every parent before its child
            assert tf.timestamp.ToNanoseconds() == log_time
            poses[tf.child_frame_id] = poses[tf.parent_frame_id] @ _pose(tf.translation, tf.rotation)
        assert poses.keys() == expected.keys(), seq
        for link, pose in expected.items():
            assert np.allclose(poses[link], pose, atol=1e-12), (seq, link)
    return len(frames)
