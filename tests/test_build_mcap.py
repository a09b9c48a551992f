"""The per-scan MCAP: Foxglove schemas, topics, frames, JPEG pass-through and boxes equal to the tables."""

from __future__ import annotations

from collections import Counter

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from scipy.spatial.transform import Rotation

from m3d2.geometry import wrap_half_pi
from m3d2.shards import ShardReader


def messages(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(schema.name, channel.topic, message.log_time, proto)
                for schema, channel, message, proto in reader.iter_decoded_messages(log_time_order=True)]


def test_mcap_content_matches_the_build(built):
    reader = ShardReader(built)
    scan = reader.keys()[0][0]
    keys = [k for k in reader.keys() if k[0] == scan]
    msgs = messages(built / "mcap" / f"{scan}.mcap")
    topics = Counter(t for _, t, _, _ in msgs)
    V = len(keys)
    assert topics["/tf"] == V and topics["/boxes"] == V and topics["/objects"] == 1
    for k in range(6):
        assert topics[f"/camera/i1_{k}/image"] == V and topics[f"/camera/i1_{k}/calibration"] == V
    schemas = {t: s for s, t, _, _ in msgs}
    assert schemas["/tf"] == "foxglove.FrameTransforms" and schemas["/boxes"] == "foxglove.SceneUpdate"
    assert schemas["/camera/i1_0/image"] == "foxglove.CompressedImage"
    assert schemas["/camera/i1_0/calibration"] == "foxglove.CameraCalibration"

    by_time: dict[int, list] = {}
    for _, topic, t, proto in msgs:
        by_time.setdefault(t, []).append((topic, proto))
    assert sorted(by_time) == [i * 1_000_000_000 for i in range(V)]  # viewpoint i at i seconds
    for i, (_, vp) in enumerate(keys):
        s = reader.sample(scan, vp, images=False)
        got = dict(by_time[i * 1_000_000_000])
        tf = {(x.parent_frame_id, x.child_frame_id): x for x in got["/tf"].transforms}
        world_ego = tf[("world", "ego")]
        np.testing.assert_allclose([world_ego.translation.x, world_ego.translation.y, world_ego.translation.z],
                                   s.position)
        for k, path in enumerate(reader.image_paths(scan, vp)):
            assert got[f"/camera/i1_{k}/image"].data == path.read_bytes()  # passed through, not re-encoded
            assert got[f"/camera/i1_{k}/image"].format == "jpeg"
            assert got[f"/camera/i1_{k}/image"].frame_id == f"i1_{k}"
            cal = got[f"/camera/i1_{k}/calibration"]
            np.testing.assert_allclose(np.reshape(cal.K, (3, 3)), s.K[k])
            x = tf[("ego", f"i1_{k}")]
            q = [x.rotation.x, x.rotation.y, x.rotation.z, x.rotation.w]
            np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), s.cam2ego[k, :3, :3], atol=1e-9)
            np.testing.assert_allclose([x.translation.x, x.translation.y, x.translation.z], s.cam2ego[k, :3, 3])
        update = got["/boxes"]
        assert len(update.deletions) == 1 and len(update.entities) == len(s.boxes)
        for entity, box in zip(update.entities, s.boxes):
            assert entity.frame_id == "ego"
            cube = entity.cubes[0]
            np.testing.assert_allclose([cube.size.x, cube.size.y, cube.size.z], box[3:6])
            np.testing.assert_allclose([cube.pose.position.x, cube.pose.position.y, cube.pose.position.z], box[:3])
            yaw = 2 * np.arctan2(cube.pose.orientation.z, cube.pose.orientation.w)
            assert abs(wrap_half_pi(yaw - box[6])) < 1e-9
