"""One MCAP file per scan with Foxglove schemas: images, calibrations, frames and boxes of every viewpoint.

Viewpoint ``i`` (in sorted order) is logged at ``i`` seconds (log and publish time, no wall clock, so the bytes
depend only on the inputs). Frames: ``world`` -> ``ego`` (the viewpoint's ego frame; it moves from viewpoint
to viewpoint) -> ``i1_0 .. i1_5`` (OpenCV cameras). Topics:

``/tf``                         foxglove.FrameTransforms  world -> ego, ego -> i1_k
``/camera/i1_<k>/image``        foxglove.CompressedImage  the source JPEG bytes, format "jpeg", frame i1_k
``/camera/i1_<k>/calibration``  foxglove.CameraCalibration  K, P = [K | 0], no distortion, frame i1_k
``/camera/i1_<k>/depth``        foxglove.CompressedImage  ``--with-depth`` only: the source depth PNG bytes (16-bit,
                                0.25 mm units), format "png", frame i1_k (builds without it have no such topic)
``/boxes``                      foxglove.SceneUpdate  the viewpoint's boxes (ego frame, replaces the previous)
``/objects``                    foxglove.SceneUpdate  every boxed object of the scan (world frame, at t = 0)
"""

from __future__ import annotations

from typing import BinaryIO

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.KeyValuePair_pb2 import KeyValuePair
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.writer import CompressionType
from mcap_protobuf.writer import Writer
from scipy.spatial.transform import Rotation

from m3d2.annotations import load_classes

WORLD_FRAME, EGO_FRAME = "world", "ego"
SECOND_NS = 1_000_000_000


def camera_frame(k: int) -> str:
    return f"i1_{k}"


def _quaternions(R: np.ndarray) -> list[Quaternion]:
    """Quaternions of (N, 3, 3) rotation matrices (one scipy call for all)."""
    return [Quaternion(x=float(x), y=float(y), z=float(z), w=float(w)) for x, y, z, w in
            Rotation.from_matrix(R).as_quat()]


def _yaw_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))


def _vector(v) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def box_entities(boxes: np.ndarray, class_ids: np.ndarray, object_ids: np.ndarray, frame: str, stamp: Timestamp,
                 alpha: float, extra: dict | None = None) -> list[SceneEntity]:
    """One SceneEntity per (N, 7) box: a cube (centre, yaw quaternion, full extents, class colour) and a text
    label above it. ``extra`` maps a metadata key to (N,) values."""
    classes = load_classes()
    out = []
    for i, (b, c, o) in enumerate(zip(boxes, class_ids, object_ids)):
        info = classes[int(c)]
        r, g, bl = (x / 255 for x in info.color)
        pose = Pose(position=_vector(b[:3]), orientation=_yaw_quaternion(b[6]))
        label = Pose(position=_vector([b[0], b[1], b[2] + b[5] / 2 + 0.1]), orientation=Quaternion(w=1.0))
        meta = [KeyValuePair(key="class", value=info.name), KeyValuePair(key="object_id", value=str(int(o)))]
        for key, values in (extra or {}).items():
            meta.append(KeyValuePair(key=key, value=str(values[i])))
        out.append(SceneEntity(
            timestamp=stamp, frame_id=frame, id=f"object_{int(o)}", frame_locked=True, metadata=meta,
            cubes=[CubePrimitive(pose=pose, size=_vector(b[3:6]), color=Color(r=r, g=g, b=bl, a=alpha))],
            texts=[TextPrimitive(pose=label, billboard=True, font_size=14.0, scale_invariant=True,
                                 color=Color(r=r, g=g, b=bl, a=1.0), text=f"{info.name} {int(o)}")],
        ))
    return out


class ScanMcapWriter:
    """Streams one scan's MCAP into an open binary file (see the module docstring for topics and frames)."""

    def __init__(self, stream: BinaryIO):
        self.writer = Writer(stream, chunk_size=4 << 20, compression=CompressionType.NONE)

    def _write(self, topic: str, message, t_ns: int) -> None:
        self.writer.write_message(topic, message, log_time=t_ns, publish_time=t_ns)

    def write_objects(self, boxes: np.ndarray, class_ids: np.ndarray, object_ids: np.ndarray) -> None:
        """The scan's world-frame boxes (M, 7) on ``/objects`` at t = 0."""
        stamp = Timestamp(seconds=0)
        entities = box_entities(boxes, class_ids, object_ids, WORLD_FRAME, stamp, alpha=0.25)
        self._write("/objects", SceneUpdate(entities=entities), 0)

    def write_viewpoint(self, index: int, position: np.ndarray, K: np.ndarray, cam2ego: np.ndarray,
                        sizes: np.ndarray, jpegs: list[bytes], boxes: np.ndarray, class_ids: np.ndarray,
                        object_ids: np.ndarray, visible_cams: np.ndarray,
                        depth_pngs: list[bytes] | None = None) -> None:
        """Log viewpoint ``index`` at ``index`` seconds: ``position`` (3,) world, ``K`` (6, 3, 3), ``cam2ego``
        (6, 4, 4), ``sizes`` (6, 2) (width, height), six JPEGs, ego-frame ``boxes`` (N, 7) with their classes,
        object ids and visibility bitmasks, and the six depth PNGs when ``depth_pngs`` is given."""
        t_ns = index * SECOND_NS
        stamp = Timestamp(seconds=index)
        transforms = [FrameTransform(timestamp=stamp, parent_frame_id=WORLD_FRAME, child_frame_id=EGO_FRAME,
                                     translation=_vector(position), rotation=Quaternion(w=1.0))]
        for k, q in enumerate(_quaternions(cam2ego[:, :3, :3])):
            transforms.append(FrameTransform(timestamp=stamp, parent_frame_id=EGO_FRAME,
                                             child_frame_id=camera_frame(k), translation=_vector(cam2ego[k, :3, 3]),
                                             rotation=q))
        self._write("/tf", FrameTransforms(transforms=transforms), t_ns)
        for k in range(len(K)):
            P = np.c_[K[k], np.zeros(3)]
            self._write(f"/camera/{camera_frame(k)}/calibration", CameraCalibration(
                timestamp=stamp, frame_id=camera_frame(k), width=int(sizes[k, 0]), height=int(sizes[k, 1]),
                distortion_model="", D=[], K=K[k].ravel().tolist(), R=np.eye(3).ravel().tolist(),
                P=P.ravel().tolist()), t_ns)
            self._write(f"/camera/{camera_frame(k)}/image", CompressedImage(
                timestamp=stamp, frame_id=camera_frame(k), data=jpegs[k], format="jpeg"), t_ns)
            if depth_pngs is not None:
                self._write(f"/camera/{camera_frame(k)}/depth", CompressedImage(
                    timestamp=stamp, frame_id=camera_frame(k), data=depth_pngs[k], format="png"), t_ns)
        entities = box_entities(boxes, class_ids, object_ids, EGO_FRAME, stamp, alpha=0.5,
                                extra={"visible_cams": [format(int(b), "06b") for b in visible_cams]})
        deletion = SceneEntityDeletion(timestamp=stamp, type=SceneEntityDeletion.ALL)
        self._write("/boxes", SceneUpdate(deletions=[deletion], entities=entities), t_ns)

    def finish(self) -> None:
        self.writer.finish()
