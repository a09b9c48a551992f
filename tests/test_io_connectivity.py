"""Connectivity files: strict reading, deterministic round trips, the Matterport3DSimulator graph rule."""

import json

import numpy as np
import pytest

from m3d2.errors import FormatError
from m3d2.io.connectivity import (
    ConnectivityNode,
    nav_graph,
    read_connectivity,
    read_scans_txt,
    unobstructed_is_symmetric,
    write_connectivity,
    write_scans_txt,
)


def _pose(x, y, z):
    pose = np.eye(4)
    pose[:3, 3] = (x, y, z)
    return pose


def _nodes():
    """Four panoramas: a-b-c on the x axis 1 m apart (z 1.5), d excluded but linked to everything."""
    pos = [(0, 0, 1.5), (1, 0, 1.5), (2, 0, 1.5), (5, 5, 1.5)]
    links = [[0, 1, 0, 1], [1, 0, 1, 1], [0, 0, 0, 1], [1, 1, 1, 0]]  # c -> b missing: asymmetric
    return [
        ConnectivityNode(image_id=name, pose=_pose(*p), included=name != "d", visible=[bool(v) for v in row],
                         unobstructed=[bool(v) for v in row], height=1.5)
        for name, p, row in zip("abcd", pos, links)
    ]


def test_round_trip_is_exact_and_deterministic(tmp_path):
    nodes = _nodes()
    nodes[0].pose[0, 1] = 0.1 + 0.2  # a float that needs all 17 digits
    write_connectivity(tmp_path / "x_connectivity.json", nodes)
    first = (tmp_path / "x_connectivity.json").read_bytes()
    back = read_connectivity(tmp_path / "x_connectivity.json")
    assert [n.image_id for n in back] == list("abcd")
    for a, b in zip(nodes, back):
        assert np.array_equal(a.pose, b.pose) and a.pose.dtype == b.pose.dtype == np.float64
        assert (a.included, a.visible, a.unobstructed, a.height) == (b.included, b.visible, b.unobstructed, b.height)
    write_connectivity(tmp_path / "y.json", back)
    assert (tmp_path / "y.json").read_bytes() == first
    assert json.loads(first)[1]["pose"][3] == 1.0  # plain JSON, row-major: translation x at index 3


def test_position_is_pose_translation():
    node = _nodes()[1]
    assert node.position.tolist() == [1.0, 0.0, 1.5]
    flat = node.pose.reshape(-1)
    assert node.position.tolist() == [flat[3], flat[7], flat[11]]


def test_nav_graph_rule():
    graph = nav_graph(_nodes())
    assert sorted(graph.nodes) == ["a", "b", "c"]  # d is not included
    # a-b both ways, b-c only from b: the graph takes either direction
    assert sorted(tuple(sorted(e)) for e in graph.edges) == [("a", "b"), ("b", "c")]
    assert graph.edges["a", "b"]["weight"] == 1.0
    assert graph.nodes["c"]["position"].tolist() == [2.0, 0.0, 1.5]
    assert not unobstructed_is_symmetric(_nodes())


def test_nav_graph_weight_is_3d_distance():
    nodes = _nodes()[:2]
    nodes = [ConnectivityNode(n.image_id, n.pose, True, [False, True], [False, True], 1.5) for n in nodes]
    nodes[1] = ConnectivityNode("b", _pose(3, 4, 13.5), True, [True, False], [True, False], 1.5)
    assert nav_graph(nodes).edges["a", "b"]["weight"] == 13.0  # sqrt(9 + 16 + 144)


def _write_raw(tmp_path, entries):
    path = tmp_path / "bad_connectivity.json"
    path.write_text(json.dumps(entries))
    return path


def _good_entry(n=1):
    return {"image_id": "a", "pose": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1], "included": True,
            "visible": [False] * n, "unobstructed": [False] * n, "height": 1.5, "extra_key": 3}


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("pose", [0.0] * 15, r"\[0\]\.pose"),
        ("pose", [0.0] * 15 + [float("nan")], r"\[0\]\.pose"),
        ("included", 1, r"\[0\]\.included"),
        ("visible", [False, False], r"\[0\]\.visible.*1 booleans"),
        ("unobstructed", [0], r"\[0\]\.unobstructed"),
        ("height", "1.5", r"\[0\]\.height"),
        ("image_id", "", r"\[0\]\.image_id"),
    ],
)
def test_bad_fields_name_file_entry_and_field(tmp_path, field, value, match):
    entry = _good_entry()
    entry[field] = value
    path = _write_raw(tmp_path, [entry])
    with pytest.raises(FormatError, match=match) as e:
        read_connectivity(path)
    assert str(path) in str(e.value)


def test_missing_key_and_duplicate_id(tmp_path):
    entry = _good_entry()
    del entry["height"]
    with pytest.raises(FormatError, match=r"\[0\]\.height.*missing"):
        read_connectivity(_write_raw(tmp_path, [entry]))
    with pytest.raises(FormatError, match=r"\[1\]\.image_id.*unique"):
        read_connectivity(_write_raw(tmp_path, [_good_entry(2), _good_entry(2)]))
    (tmp_path / "broken.json").write_text("[{")
    with pytest.raises(FormatError, match="valid JSON"):
        read_connectivity(tmp_path / "broken.json")


def test_extra_keys_allowed(tmp_path):
    nodes = read_connectivity(_write_raw(tmp_path, [_good_entry()]))
    assert nodes[0].image_id == "a" and nodes[0].included


def test_scans_txt(tmp_path):
    write_scans_txt(tmp_path / "scans.txt", ["17DRP5sb8fy", "2azQ1b91cZZ"])
    assert (tmp_path / "scans.txt").read_text() == "17DRP5sb8fy\n2azQ1b91cZZ\n"
    assert read_scans_txt(tmp_path / "scans.txt") == ["17DRP5sb8fy", "2azQ1b91cZZ"]
    (tmp_path / "dup.txt").write_text("a\n\nb\na\n")
    with pytest.raises(FormatError, match=r"dup.txt:4"):
        read_scans_txt(tmp_path / "dup.txt")
