"""``bsg navigate --record DIR``: one MCAP file per episode (``DIR/<instr_id>.mcap``) to replay in Foxglove.

An episode of n decisions has n + 1 times: decision k (k = 0 .. n-1) is logged at k seconds, where the agent stood
when it decided; the end of the episode at n seconds, where its trajectory ends (the last decision's target, or the
step limit's return to the best stop node). Log and publish time are equal and no wall clock enters, so the bytes
depend only on the inputs. Frames: ``world`` (the connectivity frame: metres, z up) and ``agent`` (at the current
viewpoint; x along the agent's heading, z up). Topics (Foxglove protobuf schemas unless said otherwise):

``/instruction``     foxglove.Log  the instruction (name = its instruction id), at 0
``/reference_path``  foxglove.SceneUpdate  line strip through the reference viewpoints, at 0 (splits with paths)
``/map``             foxglove.SceneUpdate  the agent's map, world frame: visited nodes, observed (unvisited) nodes
                     labelled with their fused probability, the current node, the edges seen from visited nodes,
                     a line to the chosen node; every time (replaces the previous)
``/agent``           foxglove.FrameTransform  world -> agent: the viewpoint's connectivity position and the heading
                     as a rotation about z; every time
``/bev``             foxglove.Grid  the BSG branch's grid scores s^l (logits, field ``score``) over the BEV cells
                     around the agent (world-aligned, placed in ``world`` at the agent); decisions only, models with
                     the BSG branch only
``/decision``        JSON (schema :data:`DECISION_SCHEMA`): the nodes the agent may choose (the map's unvisited
                     nodes) with the fused, panoramic and BSG probabilities (softmax of each one's logits over stop
                     and those nodes), the stop probabilities, the choice; at the end ``end`` (why it ended) and
                     ``object`` (REVERIE: the predicted object id, or null)
``/object``          foxglove.SceneUpdate  REVERIE: the predicted object's box (the world's ``.house`` box), at the end
``/camera/<k>``      foxglove.CompressedImage  the raw JPEG of the viewpoint's horizontal camera at yaw k (0 .. 5,
                     ``<vp>_i1_<k>.jpg``, frame ``i1_<k>``); every time, worlds with raw images only
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from foxglove_schemas_protobuf.Vector2_pb2 import Vector2
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_protobuf.schema import build_file_descriptor_set

from bsg.nav.data import Episode
from bsg.nav.graph import ScanGraph
from bsg.navigator.agent import Agent
from bsg.navigator.engine import run_policy
from m3d2.errors import InputError
from m3d2.io.atomic import write_bytes_atomic
from m3d2.io.house import read_house
from m3d2.io.images import HORIZONTAL_CAMERA, NUM_YAWS, color_image_name
from m3d2.io.layout import WorldPaths

WORLD_FRAME, AGENT_FRAME = "world", "agent"
SECOND_NS = 1_000_000_000
CAMERA_TOPICS = tuple(f"/camera/{k}" for k in range(NUM_YAWS))
TOPICS = ("/instruction", "/reference_path", "/map", "/agent", "/bev", "/decision", "/object", *CAMERA_TOPICS)
LAYOUT = Path(__file__).with_name("foxglove_layout.json")  # the Foxglove layout shipped for these topics

_PROBS = {"type": "array", "items": {"type": "number"}}
_STOP = {"type": "object", "properties": {k: {"type": "number"} for k in ("fused", "pano", "bsg")}}
DECISION_SCHEMA = {
    "title": "bsg.navigator.Decision",
    "description": "One decision of the BSG navigator (or the episode's end); probabilities in [0, 1].",
    "type": "object",
    "properties": {
        "step": {"type": "integer", "description": "decision index = log time in seconds"},
        "viewpoint": {"type": "string", "description": "where the agent stands"},
        "heading": {"type": "number", "description": "radians, simulator convention (0 = +y, clockwise)"},
        "candidates": {"type": "array", "items": {"type": "string"}, "description": "the map's unvisited nodes"},
        "adjacent": {"type": "array", "items": {"type": "boolean"}, "description": "candidate is a neighbour"},
        "fused": _PROBS,
        "pano": _PROBS,
        "bsg": _PROBS,
        "stop": _STOP,
        "chosen": {"type": ["string", "null"], "description": "the chosen node's viewpoint; null: stop"},
        "chosen_prob": {"type": "number"},
        "end": {"type": ["string", "null"], "description": "at the end: stop, step limit or return to best"},
        "object": {"type": ["integer", "null"], "description": "REVERIE, at the end: the predicted object id"},
    },
    "required": ["step", "viewpoint", "candidates", "fused", "stop", "chosen"],
}

VISITED, OBSERVED, CURRENT = Color(r=0.2, g=0.2, b=0.2, a=1.0), Color(r=1.0, g=0.6, b=0.0, a=1.0), Color(r=0.9, a=1.0)
EDGE, CHOSEN = Color(r=0.6, g=0.6, b=0.6, a=1.0), Color(r=0.1, g=0.5, b=1.0, a=1.0)
REFERENCE, OBJECT = Color(r=0.2, g=0.7, b=0.2, a=0.8), Color(r=0.8, g=0.1, b=0.8, a=0.5)


# -- what a step means: pure functions over the trace ---------------------------------------------------------------
def branch_probabilities(logits: np.ndarray, visited) -> np.ndarray:
    """(1 + N,) softmax of map-space ``logits`` (stop first) over the entries the agent may choose: stop and the
    unvisited nodes (``visited`` (N,) flags); 0 elsewhere. The fused ``probs`` of a trace step are these of its
    ``logits`` (the model masks the other entries with a large negative logit)."""
    valid = np.concatenate([[True], ~np.asarray(visited, dtype=bool)])
    z = np.asarray(logits, dtype=np.float64)
    e = np.where(valid, np.exp(z - z[valid].max()), 0.0)
    return e / e.sum()


def decision(step: dict, t: int) -> dict:
    """The ``/decision`` message of trace step ``step`` (see :meth:`bsg.navigator.agent.Agent._record`), decision
    ``t``: candidates = the map's unvisited nodes, each branch's probabilities over them, stop and the choice."""
    visited = np.asarray(step["visited"], dtype=bool)
    nodes = np.flatnonzero(~visited)
    adjacent = set(step["cand_nodes"])
    probs = {"fused": branch_probabilities(step["logits"], visited)}
    for branch in ("pano", "bsg"):
        if branch in step:
            probs[branch] = branch_probabilities(step[branch], visited)
    choice = int(np.argmax(step["probs"]))  # the agent's greedy choice (argmax of the fused probabilities)
    out = {
        "step": t,
        "viewpoint": step["viewpoint"],
        "heading": float(step["heading"]),
        "candidates": [step["map_ids"][j] for j in nodes],
        "adjacent": [int(j) in adjacent for j in nodes],
    }
    for name, p in probs.items():
        out[name] = [float(x) for x in p[nodes + 1]]
    out["stop"] = {name: float(p[0]) for name, p in probs.items()}
    out["chosen"] = None if choice == 0 else step["map_ids"][choice - 1]
    out["chosen_prob"] = float(probs["fused"][choice])
    return out


def end_reason(last: dict, final_viewpoint: str) -> str:
    """Why an episode whose last decision is ``last`` (a :func:`decision`) ended at ``final_viewpoint``."""
    if last["chosen"] is None:
        return "stop"
    return "step limit" if last["chosen"] == final_viewpoint else "return to best"


def heading_rotation(heading: float) -> Quaternion:
    """The rotation about +z taking +x to the direction of simulator ``heading`` (0 faces +y, clockwise seen from
    above: the direction (sin h, cos h)), i.e. by yaw = pi / 2 - heading."""
    yaw = np.pi / 2 - float(heading)
    return Quaternion(x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))


@dataclass(frozen=True)
class GridLayout:
    """A world-aligned regular BEV grid: ``order`` (rows * cols,) the cell index of each grid cell in row-major
    order (rows along +y, columns along +x, Foxglove's Grid), ``size`` (2,) the cell size, ``origin`` (2,) the
    lower-left corner relative to the agent (metres)."""

    order: np.ndarray
    rows: int
    cols: int
    size: np.ndarray
    origin: np.ndarray

    @classmethod
    def of(cls, cells) -> GridLayout | None:
        """The layout of (Q, 2) ego-frame cell centres (cell i = h * bev_w + w), None when they are no full grid."""
        cells = np.round(np.asarray(cells, dtype=np.float64), 6)
        xs, ys = np.unique(cells[:, 0]), np.unique(cells[:, 1])
        if len(xs) < 2 or len(ys) < 2 or len(xs) * len(ys) != len(cells):
            return None
        col, row = np.searchsorted(xs, cells[:, 0]), np.searchsorted(ys, cells[:, 1])
        flat = row * len(xs) + col
        if len(np.unique(flat)) != len(cells):
            return None
        order = np.empty(len(cells), dtype=np.int64)
        order[flat] = np.arange(len(cells))
        size = np.array([np.diff(xs).mean(), np.diff(ys).mean()])
        return cls(order, len(ys), len(xs), size, np.array([xs[0], ys[0]]) - size / 2)


# -- Foxglove messages ----------------------------------------------------------------------------------------------
def _point(p) -> Point3:
    return Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _pose(p, q: Quaternion | None = None) -> Pose:
    return Pose(position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])), orientation=q or Quaternion(w=1.0))


def _spheres(positions, size: float, color: Color) -> list[SpherePrimitive]:
    return [SpherePrimitive(pose=_pose(p), size=Vector3(x=size, y=size, z=size), color=color) for p in positions]


def _text(p, text: str, color: Color) -> TextPrimitive:
    above = np.asarray(p, dtype=np.float64) + [0.0, 0.0, 0.3]
    return TextPrimitive(pose=_pose(above), billboard=True, font_size=14.0, scale_invariant=True, color=color,
                         text=text)


def map_scene(step: dict, stamp: Timestamp, here: int, chosen: int | None, labels: dict[int, str]) -> SceneUpdate:
    """The map of trace ``step`` with node ``here`` current, a line to node ``chosen`` (None: none) and a text
    above each node of ``labels``; it replaces every entity of the previous ``/map`` message."""
    pos, visited = np.asarray(step["map_positions"]), np.asarray(step["visited"], dtype=bool)
    visited[here] = True
    edges = np.asarray(step["edges"], dtype=np.int64).reshape(-1, 2)

    def entity(name: str, **primitives) -> SceneEntity:
        return SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id=name, **primitives)

    entities = [
        entity("edges", lines=[LinePrimitive(type=LinePrimitive.LINE_LIST, thickness=2.0, scale_invariant=True,
                                             color=EDGE, points=[_point(pos[i]) for i in edges.ravel()])]),
        entity("visited", spheres=_spheres(pos[visited], 0.3, VISITED)),
        entity("observed", spheres=_spheres(pos[~visited], 0.25, OBSERVED),
               texts=[_text(pos[j], text, OBSERVED) for j, text in labels.items()]),
        entity("current", spheres=_spheres(pos[[here]], 0.45, CURRENT)),
    ]
    if chosen is not None:
        entities.append(entity("chosen", lines=[LinePrimitive(
            type=LinePrimitive.LINE_STRIP, thickness=5.0, scale_invariant=True, color=CHOSEN,
            points=[_point(pos[here]), _point(pos[chosen])])]))
    return SceneUpdate(deletions=[SceneEntityDeletion(timestamp=stamp, type=SceneEntityDeletion.ALL)],
                       entities=entities)


@cache
def _schema_data(message_type) -> tuple[str, str, bytes]:
    """(name, schema encoding, data) of a protobuf message type (None: the ``/decision`` JSON), built once per
    process (a protobuf file descriptor set takes milliseconds)."""
    if message_type is None:
        return DECISION_SCHEMA["title"], "jsonschema", json.dumps(DECISION_SCHEMA).encode()
    data = build_file_descriptor_set(message_class=message_type).SerializeToString()
    return message_type.DESCRIPTOR.full_name, "protobuf", data


def reference_scene(path: np.ndarray, stamp: Timestamp) -> SceneUpdate:
    """A line strip through the (P, 3) world positions of the reference ``path`` and a sphere at its goal."""
    line = LinePrimitive(type=LinePrimitive.LINE_STRIP, thickness=6.0, scale_invariant=True, color=REFERENCE,
                         points=[_point(p) for p in path])
    return SceneUpdate(entities=[SceneEntity(
        timestamp=stamp, frame_id=WORLD_FRAME, id="reference_path", lines=[line],
        spheres=_spheres(path[[-1]], 0.5, REFERENCE), texts=[_text(path[-1], "goal", REFERENCE)])])


def object_scene(box: np.ndarray, obj_id: int, stamp: Timestamp) -> SceneUpdate:
    """A cube of the (7,) world box ``(cx, cy, cz, dx, dy, dz, yaw)`` (yaw about +z from +x) and its label."""
    yaw = Quaternion(z=float(np.sin(box[6] / 2)), w=float(np.cos(box[6] / 2)))
    cube = CubePrimitive(pose=_pose(box[:3], yaw), size=Vector3(x=float(box[3]), y=float(box[4]), z=float(box[5])),
                         color=OBJECT)
    label = _text(np.asarray(box[:3]) + [0.0, 0.0, box[5] / 2], f"predicted object {obj_id}", OBJECT)
    return SceneUpdate(entities=[SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id="object", cubes=[cube],
                                             texts=[label])])


class EpisodeMcapWriter:
    """Streams one episode's MCAP into a binary stream (see the module docstring for topics and frames)."""

    def __init__(self, stream):
        self.writer = McapWriter(stream, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        self.writer.start(profile="", library="bsg navigate --record")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}

    def _channel(self, topic: str, message) -> int:
        if topic not in self._channels:
            name, encoding, data = _schema_data(None if message is None else type(message))
            if name not in self._schemas:
                self._schemas[name] = self.writer.register_schema(name=name, encoding=encoding, data=data)
            message_encoding = "json" if message is None else "protobuf"
            self._channels[topic] = self.writer.register_channel(topic, message_encoding, self._schemas[name])
        return self._channels[topic]

    def write(self, topic: str, message, t: int) -> None:
        """A protobuf ``message`` on ``topic`` at ``t`` seconds."""
        self.writer.add_message(self._channel(topic, message), log_time=t * SECOND_NS, publish_time=t * SECOND_NS,
                                data=message.SerializeToString())

    def write_json(self, topic: str, value: dict, t: int) -> None:
        self.writer.add_message(self._channel(topic, None), log_time=t * SECOND_NS, publish_time=t * SECOND_NS,
                                data=json.dumps(value, separators=(",", ":")).encode())

    def finish(self) -> None:
        self.writer.finish()


def episode_mcap(ep: Episode, graph: ScanGraph, steps: list[dict], entry: dict, layout: GridLayout | None,
                 cameras: CameraImages | None, box: np.ndarray | None) -> bytes:
    """The MCAP bytes of one episode: its trace ``steps`` (:attr:`Agent.trace`), its submission ``entry``, the BEV
    ``layout`` (None: no ``/bev``), the raw ``cameras`` (None: no ``/camera/<k>``) and the (7,) world ``box`` of the
    predicted object (REVERIE; None: no ``/object``)."""
    buf = io.BytesIO()
    out = EpisodeMcapWriter(buf)
    zero = Timestamp(seconds=0)
    out.write("/instruction", Log(timestamp=zero, level=Log.INFO, message=ep.instruction, name=ep.instr_id), 0)
    if ep.has_goal:
        out.write("/reference_path", reference_scene(graph.positions[graph.indices(ep.path)], zero), 0)
    decisions = [decision(step, t) for t, step in enumerate(steps)]
    final, heading = entry["trajectory"][-1][0], entry["trajectory"][-1][1]
    for t, (step, d) in enumerate(zip(steps, decisions)):
        stamp = Timestamp(seconds=t)
        index = {vp: j for j, vp in enumerate(step["map_ids"])}
        here = index[step["viewpoint"]]
        labels = {index[vp]: f"{100 * p:.0f} %" for vp, p in zip(d["candidates"], d["fused"])}
        chosen = None if d["chosen"] is None else index[d["chosen"]]
        out.write("/map", map_scene(step, stamp, here, chosen, labels), t)
        _write_pose(out, step["viewpoint"], step["position"], step["heading"], t, cameras, ep.scan)
        if layout is not None and "grid" in step:
            out.write("/bev", _grid(step["grid"], layout, step["position"], stamp), t)
        out.write_json("/decision", d, t)
    # the end: where the trajectory ends, on the last map
    n, last = len(steps), steps[-1]
    stamp = Timestamp(seconds=n)
    index = {vp: j for j, vp in enumerate(last["map_ids"])}
    out.write("/map", map_scene(last, stamp, index[final], None, {}), n)
    _write_pose(out, final, graph.positions[graph.index[final]], heading, n, cameras, ep.scan)
    pred = entry.get("predObjId")
    pred = None if pred is None or pred < 0 else int(pred)
    out.write_json("/decision", {"step": n, "viewpoint": final, "heading": float(heading), "candidates": [],
                                 "fused": [], "stop": {}, "chosen": None, "end": end_reason(decisions[-1], final),
                                 "object": pred}, n)
    if box is not None:
        out.write("/object", object_scene(box, pred, stamp), n)
    out.finish()
    return buf.getvalue()


def _write_pose(out: EpisodeMcapWriter, viewpoint: str, position, heading: float, t: int, cameras, scan: str):
    stamp = Timestamp(seconds=t)
    out.write("/agent", FrameTransform(timestamp=stamp, parent_frame_id=WORLD_FRAME, child_frame_id=AGENT_FRAME,
                                       translation=Vector3(x=float(position[0]), y=float(position[1]),
                                                           z=float(position[2])),
                                       rotation=heading_rotation(heading)), t)
    jpegs = cameras.get(scan, viewpoint) if cameras is not None else None
    for k, data in enumerate(jpegs or ()):
        out.write(CAMERA_TOPICS[k], CompressedImage(timestamp=stamp, frame_id=f"i{HORIZONTAL_CAMERA}_{k}", data=data,
                                                    format="jpeg"), t)


def _grid(scores: np.ndarray, layout: GridLayout, position, stamp: Timestamp) -> Grid:
    data = np.asarray(scores, dtype="<f4")[layout.order]
    corner = [position[0] + layout.origin[0], position[1] + layout.origin[1], position[2]]
    return Grid(timestamp=stamp, frame_id=WORLD_FRAME, pose=_pose(corner), column_count=layout.cols,
                cell_size=Vector2(x=float(layout.size[0]), y=float(layout.size[1])), row_stride=4 * layout.cols,
                cell_stride=4, fields=[PackedElementField(name="score", offset=0, type=PackedElementField.FLOAT32)],
                data=data.tobytes())


# -- what the world gives: raw images, object boxes -----------------------------------------------------------------
class CameraImages:
    """The JPEG bytes of a viewpoint's six horizontal views, ``v1/scans/<scan>/undistorted_color_images/
    <viewpoint>_i1_<k>.jpg`` of the world (the viewpoint id is the panorama name); None for a viewpoint without all
    six (a world without raw images: ``missing`` lists the scans)."""

    def __init__(self, world: WorldPaths):
        self.world, self.missing = world, []
        self._cache: dict[tuple[str, str], list[bytes] | None] = {}

    def get(self, scan: str, viewpoint: str) -> list[bytes] | None:
        key = (scan, viewpoint)
        if key not in self._cache:
            if len(self._cache) > 1024:  # the viewpoints of a batch's episodes: recomputed when needed again
                self._cache.clear()
            folder = self.world.scan(scan).color_dir
            paths = [folder / color_image_name(viewpoint, HORIZONTAL_CAMERA, k) for k in range(NUM_YAWS)]
            if all(p.is_file() for p in paths):
                self._cache[key] = [p.read_bytes() for p in paths]
            else:
                self._cache[key] = None
                if scan not in self.missing:
                    self.missing.append(scan)
        return self._cache[key]


class ObjectBoxes:
    """The (7,) world box (:func:`m3d2.geometry.canonical_boxes`) of a scan's ``.house`` object by its index (the
    REVERIE object id); None when the world has no ``.house`` file for the scan or no such object."""

    def __init__(self, world: WorldPaths):
        self.world, self.missing = world, []
        self._boxes: dict[str, dict[int, np.ndarray]] = {}

    def get(self, scan: str, obj_id: int) -> np.ndarray | None:
        if scan not in self._boxes:
            path = self.world.scan(scan).house
            self._boxes[scan] = {o.index: o.box() for o in read_house(path).objects} if path.is_file() else {}
        box = self._boxes[scan].get(obj_id)
        if box is None and scan not in self.missing:
            self.missing.append(scan)
        return box


# -- the rollouts, recorded -----------------------------------------------------------------------------------------
def record_rollouts(agent: Agent, episodes: list[Episode], batch_size: int, object_goal: bool, out_dir,
                    echo=None) -> list[dict]:
    """:func:`~bsg.navigator.engine.run_policy` of ``episodes`` batch by batch (the same batches, so the same
    entries), every episode traced and written to ``out_dir/<instr_id>.mcap`` after its batch."""
    out_dir = Path(out_dir)
    bad = [ep.instr_id for ep in episodes if not ep.instr_id or any(c in ep.instr_id for c in "/\\")]
    if bad:
        raise InputError(f"--record: instruction id {bad[0]!r} cannot name a file")
    world = agent.env.world
    cells = getattr(agent.stores.bev, "cell_centres", None)
    layout = GridLayout.of(cells) if cells is not None and agent.model.use_bsg else None
    cameras, boxes = CameraImages(world.paths), ObjectBoxes(world.paths)
    entries = []
    try:
        for i in range(0, len(episodes), batch_size):
            batch = episodes[i : i + batch_size]
            agent.trace = {}
            got = run_policy(agent, batch, batch_size, object_goal)
            for b, (ep, entry) in enumerate(zip(batch, got)):
                pred = entry.get("predObjId", -1)
                box = boxes.get(ep.scan, int(pred)) if pred is not None and pred >= 0 else None
                data = episode_mcap(ep, world.graph(ep.scan), agent.trace[b], entry, layout, cameras, box)
                write_bytes_atomic(out_dir / f"{ep.instr_id}.mcap", data)
            entries += got
    finally:
        agent.trace = None
    if echo is not None:
        if cells is not None and agent.model.use_bsg and layout is None:
            echo("--record: the BEV cells are no regular grid: no /bev channel")
        if cameras.missing:
            echo(f"--record: no raw images for scan {cameras.missing[0]} (and {len(cameras.missing) - 1} more) under "
                 f"{world.paths.scans_root}: no /camera channels for their viewpoints")
        if boxes.missing:
            echo(f"--record: no .house box for the predicted objects of scan {boxes.missing[0]}: their ids are in "
                 "/decision, no /object")
        echo(f"--record: {len(episodes)} episodes -> {out_dir} (Foxglove layout: {LAYOUT})")
    return entries
