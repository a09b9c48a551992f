"""``bsg navigate --record``: one Foxglove MCAP per episode, read back message by message against the submission,
the connectivity and the world's raw files; the submission unchanged; the shipped layout names the recorded topics;
``show-nav`` on the same trace; the pure parts (probabilities, heading, grid layout) by hand."""

from __future__ import annotations

import importlib.resources
import importlib.util
import json
import shutil
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import torch
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from nav_fixtures import TINY_NAVIGATOR, FakeBev, FakePano, cell_grid
from pretrain_fixtures import FakeObjects

from bsg.cli import main as bsg
from bsg.features import ViewpointObjects, write_bev_store, write_object_store, write_pano_store
from bsg.nav.data import load_episodes
from bsg.nav.env import NavEnv
from bsg.nav.world import NavWorld
from bsg.navigator.agent import Agent
from bsg.navigator.engine import budget_of, load_navigator
from bsg.navigator.record import (
    CAMERA_TOPICS,
    DECISION_SCHEMA,
    LAYOUT,
    TOPICS,
    GridLayout,
    branch_probabilities,
    decision,
    heading_rotation,
)
from bsg.navigator.stores import open_stores
from m3d2.io.house import read_house
from m3d2.io.images import color_image_name

RUN_SETTINGS = [*TINY_NAVIGATOR, "train.max_steps=2", "train.batch_size=2", "train.eval_every=2",
                "train.ckpt_every=1", "train.log_every=1", "data.val_episodes=2"]
TOOLS = Path(__file__).resolve().parents[1] / "tools"
SCHEMAS = {"/instruction": "foxglove.Log", "/reference_path": "foxglove.SceneUpdate", "/map": "foxglove.SceneUpdate",
           "/agent": "foxglove.FrameTransform", "/bev": "foxglove.Grid", "/decision": DECISION_SCHEMA["title"],
           "/object": "foxglove.SceneUpdate", **{t: "foxglove.CompressedImage" for t in CAMERA_TOPICS}}


@pytest.fixture(scope="module")
def run(tiny_world, tmp_path_factory):
    """Stores of the tiny world on disk (made-up features) and a two-step REVERIE run with objects: its greedy
    episodes walk several steps and end on a predicted object."""
    root = tmp_path_factory.mktemp("nav_record")
    world = NavWorld(tiny_world)
    bev, pano, objects = FakeBev(world), FakePano(world), FakeObjects(world)
    keys = sorted(bev.keys())
    write_bev_store(root / "bev", keys, [np.stack([bev.get(*k) for k in keys])], bev.cell_centres, "float32",
                    {"grid": {"bev_h": 11, "bev_w": 11}})
    angles = np.stack([pano.angles(*k) for k in keys])
    write_pano_store(root / "pano", keys, [np.stack([pano.get(*k) for k in keys])], angles, "float32", {})
    items = [ViewpointObjects(objects.get(*k), *objects.objects(*k)) for k in keys]
    write_object_store(root / "objects", keys, items, "float32", {})
    stores = ["--bev", str(root / "bev"), "--pano", str(root / "pano"), "--objects", str(root / "objects")]
    args = ["train-nav", "--dataset", "reverie", "--data", str(tiny_world), *stores, "--out", str(root / "run"),
            "--config", "nav_demo", "--no-progress"]
    assert bsg(args + [x for s in RUN_SETTINGS for x in ("--set", s)]) == 0
    return root, stores, root / "run" / "best.pt"


@pytest.fixture(scope="module")
def recorded(run, tiny_world, tmp_path_factory):
    """The submissions of val_unseen without and with ``--record``, and the recordings' folder."""
    _, stores, ckpt = run
    out = tmp_path_factory.mktemp("recorded")
    _navigate(ckpt, tiny_world, stores, out / "plain.json")
    _navigate(ckpt, tiny_world, stores, out / "recorded.json", "--record", str(out / "rec"))
    return out / "plain.json", out / "recorded.json", out / "rec"


def _navigate(ckpt, data, stores, out, *extra, split="val_unseen"):
    assert bsg(["navigate", "--ckpt", str(ckpt), "--data", str(data), "--dataset", "reverie", "--split", split,
                *stores, "-o", str(out), "--batch-size", "4", *extra]) == 0


def read_mcap(path) -> tuple[dict[str, str], dict[str, list[tuple[int, object]]]]:
    """(topic -> schema name, topic -> [(log time ns, decoded message)]) of one file, in file order."""
    decoders, schemas, messages = DecoderFactory(), {}, defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            schemas[channel.topic] = schema.name
            if channel.message_encoding == "json":
                assert schema.encoding == "jsonschema" and json.loads(schema.data) == DECISION_SCHEMA
                value = json.loads(message.data)
            else:
                value = decoders.decoder_for(channel.message_encoding, schema)(message.data)
            messages[channel.topic].append((message.log_time, value))
    return schemas, messages


def _xyz(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


def test_record_writes_one_replayable_mcap_per_episode_and_the_same_submission(recorded, tiny_world):
    plain, with_record, folder = recorded
    assert plain.read_bytes() == with_record.read_bytes()
    world = NavWorld(tiny_world)
    episodes = {ep.instr_id: ep for ep in load_episodes(world, "reverie", "val_unseen")}
    entries = json.loads(with_record.read_text())
    assert sorted(p.name for p in folder.iterdir()) == sorted(f"{i}.mcap" for i in episodes)
    moved = 0
    for entry in entries:
        ep = episodes[entry["instr_id"]]
        graph = world.graph(ep.scan)
        schemas, msgs = read_mcap(folder / f"{ep.instr_id}.mcap")
        assert schemas == {t: SCHEMAS[t] for t in TOPICS}  # every topic: this world has images and .house boxes
        decisions = [m for _, m in msgs["/decision"]]
        n = len(decisions) - 1  # n decisions, then the end
        times = [t for topic in msgs for t, _ in msgs[topic]]
        assert min(times) == 0 and max(times) == n * 10**9
        seconds = {"/instruction": [0], "/reference_path": [0], "/object": [n], "/bev": list(range(n))}
        for topic, rows in msgs.items():  # one message a time, in time order (the grid: decisions only)
            assert [t for t, _ in rows] == [k * 10**9 for k in seconds.get(topic, range(n + 1))], topic
        assert msgs["/instruction"][0][1].message == ep.instruction and msgs["/instruction"][0][1].name == ep.instr_id
        (line,) = msgs["/reference_path"][0][1].entities[0].lines
        np.testing.assert_allclose([_xyz(p) for p in line.points], graph.positions[graph.indices(ep.path)])
        # the poses: the connectivity positions of the viewpoints where the agent decided, then where it ended
        viewpoints = [d["viewpoint"] for d in decisions]
        for (_, tf), vp, d in zip(msgs["/agent"], viewpoints, decisions):
            assert (tf.parent_frame_id, tf.child_frame_id) == ("world", "agent")
            np.testing.assert_array_equal(_xyz(tf.translation), graph.positions[graph.index[vp]])
            q = heading_rotation(d["heading"])
            np.testing.assert_allclose([tf.rotation.z, tf.rotation.w], [q.z, q.w])
        # each decision's choice is where the next one stands (the last one's: where the episode ends, unless the
        # step limit sends the agent back to its best stop node); the walk through them is the submission's
        trajectory = [vp for vp, _, _ in entry["trajectory"]]
        last = decisions[n - 1]["chosen"]
        for k, d in enumerate(decisions[:n]):
            assert d["chosen"] == viewpoints[k + 1] or k == n - 1
            assert d["chosen"] is not None or k == n - 1
            for branch in ("fused", "pano", "bsg"):
                assert sum(d[branch]) + d["stop"][branch] == pytest.approx(1.0)
            assert len(d["candidates"]) == len(d["fused"]) == len(d["pano"]) == len(d["bsg"]) == len(d["adjacent"])
        end = decisions[n]
        assert end["viewpoint"] == trajectory[-1] and end["object"] == entry["predObjId"]
        assert end["end"] == ("stop" if last is None else "step limit" if last == trajectory[-1] else "return to best")
        walk = viewpoints[:n] + ([last] if last is not None else []) + ([end["viewpoint"]] if end["end"] ==
                                                                         "return to best" else [])
        at = 0
        for k, vp in enumerate(walk):  # a route never passes through its own target: the first match is the arrival
            at = trajectory.index(vp, at + (k > 0))
            if k < n:  # the heading there: the episode's at the start, then that of the last edge walked
                assert decisions[k]["heading"] == pytest.approx(entry["trajectory"][at][1])
        assert at == len(trajectory) - 1 and end["heading"] == pytest.approx(entry["trajectory"][-1][1])
        moved += len(trajectory) > 1
        # the map: the current node, the chosen node's line, labels on the unvisited nodes
        for (_, scene), vp, d in zip(msgs["/map"], viewpoints, decisions):
            ents = {e.id: e for e in scene.entities}
            np.testing.assert_array_equal(_xyz(ents["current"].spheres[0].pose.position),
                                          graph.positions[graph.index[vp]])
            assert ("chosen" in ents) == (d["chosen"] is not None)
            assert len(ents["observed"].texts) == len(d["candidates"])
            assert len(ents["edges"].lines[0].points) % 2 == 0 and ents["edges"].lines[0].points
        # the BEV grid: 11 x 11 cells of 10/11 m, its corner 5 m below-left of the agent
        for (_, grid), vp in zip(msgs["/bev"], viewpoints):
            assert grid.column_count == 11 and len(grid.data) == 121 * 4 and grid.row_stride == 44
            np.testing.assert_allclose([grid.cell_size.x, grid.cell_size.y], [10 / 11] * 2, rtol=1e-6)
            np.testing.assert_allclose(_xyz(grid.pose.position), graph.positions[graph.index[vp]] - [5, 5, 0],
                                       atol=1e-5)
            assert np.isfinite(np.frombuffer(grid.data, dtype="<f4")).all()
        # the cameras: the raw horizontal JPEGs of the viewpoint, byte for byte
        color = tiny_world / "v1" / "scans" / ep.scan / "undistorted_color_images"
        for k, topic in enumerate(CAMERA_TOPICS):
            for (_, image), vp in zip(msgs[topic], viewpoints):
                assert image.format == "jpeg" and image.data == (color / color_image_name(vp, 1, k)).read_bytes()
        # the predicted object: its .house box
        house = {o.index: o.box() for o in read_house(tiny_world / "v1" / "scans" / ep.scan / "house_segmentations"
                                                      / f"{ep.scan}.house").objects}
        (cube,) = msgs["/object"][0][1].entities[0].cubes
        box = house[entry["predObjId"]]
        np.testing.assert_allclose(_xyz(cube.pose.position), box[:3])
        np.testing.assert_allclose(_xyz(cube.size), box[3:6])
    assert moved  # the run walks: the test compares decisions with real routes


def test_a_world_without_raw_images_or_houses_records_no_camera_or_object_and_says_so_once(run, tiny_world,
                                                                                            tmp_path, capsys):
    root, stores, ckpt = run
    bare = tmp_path / "bare"  # connectivity and tasks only: what a navigation-only download holds
    for part in ("connectivity", "tasks"):
        shutil.copytree(tiny_world / part, bare / part)
    _navigate(ckpt, bare, stores, tmp_path / "sub.json", "--record", str(tmp_path / "rec"), split="test")
    out = capsys.readouterr().out
    assert out.count("no raw images") == 1 and out.count("no .house box") == 1
    for path in (tmp_path / "rec").iterdir():
        schemas, msgs = read_mcap(path)
        assert set(schemas) == {"/instruction", "/map", "/agent", "/bev", "/decision"}  # test split: no reference
        assert len(msgs["/agent"]) == len(msgs["/decision"]) == len(msgs["/bev"]) + 1


def test_the_shipped_layout_opens_exactly_the_recorded_topics():
    layout = json.loads(importlib.resources.files("bsg.navigator").joinpath("foxglove_layout.json").read_text())
    assert LAYOUT.read_text() == json.dumps(layout, indent=2) + "\n"
    named = set()

    def walk(value):  # topics are keys (the 3D panel's) or values (image topics, message paths /decision.stop.x)
        if isinstance(value, dict):
            for k, v in value.items():
                walk(k)
                walk(v)
        elif isinstance(value, list):
            for v in value:
                walk(v)
        elif isinstance(value, str) and value.startswith("/"):
            named.add(value.split(".")[0])

    walk(layout["configById"])
    assert named == set(TOPICS)
    configs = layout["configById"]
    assert configs["3D!map"]["followTf"] == "agent"

    def panels(node):  # every panel the layout tree shows, tabs included
        if isinstance(node, str):
            yield node
            for tab in configs[node].get("tabs", []):
                yield from panels(tab["layout"])
        else:
            yield from panels(node["first"])
            yield from panels(node["second"])

    assert sorted(panels(layout["layout"])) == sorted(configs)


def test_show_nav_draws_the_steps_of_the_trace_navigate_records(run, recorded, tiny_world, tmp_path):
    _, stores, ckpt = run
    ep = load_episodes(NavWorld(tiny_world), "reverie", "val_unseen")[1]
    _, msgs = read_mcap(recorded[2] / f"{ep.instr_id}.mcap")
    assert bsg(["show-nav", "--ckpt", str(ckpt), "--data", str(tiny_world), "--dataset", "reverie", "--split",
                "val_unseen", *stores, "--instr-id", ep.instr_id, "-o", str(tmp_path / "show")]) == 0
    assert len(list((tmp_path / "show").glob("step_*.png"))) == len(msgs["/bev"])


def test_the_drawing_tool_draws_a_step_from_the_recording_alone(recorded):
    spec = importlib.util.spec_from_file_location("draw_nav_record", TOOLS / "draw_nav_record.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    path = sorted(recorded[2].iterdir())[0]
    rec = tool.read_recording(path)
    assert sorted(rec["/decision"]) == sorted(rec["/agent"]) == list(range(len(rec["/bev"]) + 1))
    png = tool.draw_step(rec, 1)
    assert png.startswith(b"\x89PNG") and len(png) > 10_000


def test_a_batch_traces_every_episode_as_it_traces_each_alone(run, tiny_world):
    root, stores, ckpt = run
    model, cfg, tok, _ = load_navigator(str(ckpt))
    model.eval()
    world = NavWorld(tiny_world)
    opened = open_stores(stores[1], stores[3], stores[5])
    episodes = load_episodes(world, "reverie", "val_unseen")[:3]
    budget = budget_of(cfg, "reverie")

    def trace(batch):
        agent = Agent(model, cfg, NavEnv(world, max_actions=budget + 1), tok, opened, "cpu", False, budget)
        agent.trace = {}
        with torch.no_grad():
            agent.rollout(batch, "argmax")
        return agent.trace

    together = trace(episodes)
    for b, ep in enumerate(episodes):
        (alone,) = trace([ep]).values()
        assert len(together[b]) == len(alone)
        for a, s in zip(together[b], alone):
            assert a["viewpoint"] == s["viewpoint"] and a["map_ids"] == s["map_ids"]
            assert len(a["probs"]) == 1 + len(a["map_ids"])  # the batch's padding is cut
            np.testing.assert_array_equal(a["edges"], s["edges"])
            for key in ("probs", "logits", "pano", "bsg", "grid"):
                np.testing.assert_allclose(a[key], s[key], rtol=1e-4, atol=1e-4)
            assert decision(a, 0)["chosen"] == decision(s, 0)["chosen"]


# -- the pure parts, by hand ---------------------------------------------------------------------------------------
def test_branch_probabilities_are_a_softmax_over_stop_and_the_unvisited_nodes():
    p = branch_probabilities(np.array([0.0, 5.0, np.log(2.0), np.log(3.0)]), [True, False, False])
    np.testing.assert_allclose(p, [1 / 6, 0.0, 2 / 6, 3 / 6])
    step = {"visited": [True, False, False], "cand_nodes": [2], "map_ids": ["a", "b", "c"], "viewpoint": "a",
            "heading": 0.5, "logits": np.log([1.0, 1e-9, 2.0, 3.0]), "probs": np.array([1, 0, 2, 3]) / 6}
    d = decision(step, 4)
    assert d["candidates"] == ["b", "c"] and d["adjacent"] == [False, True] and d["chosen"] == "c"
    np.testing.assert_allclose(d["fused"], [2 / 6, 3 / 6], atol=1e-9)
    assert d["stop"] == {"fused": pytest.approx(1 / 6)} and d["chosen_prob"] == pytest.approx(0.5)


@pytest.mark.parametrize(("heading", "forward"), [(0.0, (0, 1)), (np.pi / 2, (1, 0)), (np.pi, (0, -1)),
                                                  (-np.pi / 2, (-1, 0))])
def test_the_agent_frame_x_axis_points_along_the_simulator_heading(heading, forward):
    q = heading_rotation(heading)
    yaw = 2 * np.arctan2(q.z, q.w)
    np.testing.assert_allclose([np.cos(yaw), np.sin(yaw)], forward, atol=1e-12)


def test_grid_layout_puts_the_cells_row_major_along_y_then_x_whatever_their_order():
    cells = cell_grid(3, 1.5)  # 3 x 3 cells of 1 m centred on the agent, cell i = h * 3 + w
    rng = np.random.default_rng(0)
    perm = rng.permutation(9)
    layout = GridLayout.of(cells[perm])
    assert (layout.rows, layout.cols) == (3, 3)
    np.testing.assert_allclose(layout.size, [1, 1])
    np.testing.assert_allclose(layout.origin, [-1.5, -1.5])
    np.testing.assert_array_equal(perm[layout.order], np.arange(9))  # grid cell (r, c) is cell r * 3 + c
    assert GridLayout.of(cells[:8]) is None
