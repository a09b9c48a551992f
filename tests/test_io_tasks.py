"""R2R / REVERIE / BBoxes files: strict reading, instruction ids, exact round trips."""

import json

import pytest

from m3d2.errors import FormatError
from m3d2.io.tasks import (
    BBoxEntry,
    R2RItem,
    ReverieItem,
    read_bboxes,
    read_r2r,
    read_reverie,
    write_bboxes,
    write_r2r,
    write_reverie,
)

SCAN = "17DRP5sb8fy"


def _r2r():
    return [
        R2RItem(path_id=7, scan=SCAN, path=["a", "b", "c"], heading=1.25, instructions=["go", "walk", "move"],
                distance=2.0),
        R2RItem(path_id=9, scan=SCAN, path=["c"], heading=0.0, instructions=["stay"]),  # test-split item
    ]


def test_r2r_round_trip_and_instr_ids(tmp_path):
    items = _r2r()
    items[0].extra = {"shortest_path": ["a", "c"], "first_path_id": 3}
    write_r2r(tmp_path / "R2R_x.json", items)
    data = (tmp_path / "R2R_x.json").read_bytes()
    back = read_r2r(tmp_path / "R2R_x.json")
    assert back == items
    assert back[0].instr_ids == ["7_0", "7_1", "7_2"]
    assert back[1].distance is None and "distance" not in json.loads(data)[1]
    write_r2r(tmp_path / "again.json", back)
    assert (tmp_path / "again.json").read_bytes() == data


def test_reverie_round_trip_and_instr_ids(tmp_path):
    items = [
        ReverieItem(path_id=5, scan=SCAN, path=["a", "b"], heading=0.5, instructions=["find the cup"],
                    distance=1.0, obj_id=42, id="5_42", instructions_l=["go to the kitchen and find the cup"]),
        ReverieItem(path_id=6, scan=SCAN, path=["a"], heading=0.5, instructions=["x", "y"], id="t6"),
    ]
    write_reverie(tmp_path / "REVERIE_x.json", items)
    raw = json.loads((tmp_path / "REVERIE_x.json").read_text())
    assert raw[0]["objId"] == 42 and "objId" not in raw[1]
    back = read_reverie(tmp_path / "REVERIE_x.json")
    assert back == items
    assert back[0].instr_ids == ["5_42_0"]
    assert back[1].instr_ids == ["t6_0", "t6_1"]  # no target: the id names the instruction (DUET rule)


def _write(tmp_path, data, name="R2R_bad.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def _entry(**kw):
    e = {"distance": 2.0, "scan": SCAN, "path_id": 12, "path": ["a", "b"], "heading": 0.0, "instructions": ["go"]}
    e.update(kw)
    return e


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"path": []}, r"\[1\]\.path \(path_id 12\)"),
        ({"path": ["a", 3]}, r"\[1\]\.path \(path_id 12\)"),
        ({"heading": None}, r"\[1\]\.heading \(path_id 12\)"),
        ({"distance": "far"}, r"\[1\]\.distance"),
        ({"instructions": "go"}, r"\[1\]\.instructions"),
        ({"path_id": "12"}, r"\[1\]\.path_id'"),
        ({"scan": 3}, r"\[1\]\.scan"),
    ],
)
def test_r2r_errors_name_entry_path_id_and_field(tmp_path, kw, match):
    path = _write(tmp_path, [_entry(path_id=1), _entry(**kw)])
    with pytest.raises(FormatError, match=match) as e:
        read_r2r(path)
    assert str(path) in str(e.value) and e.value.line is None


def test_r2r_missing_key_and_duplicates(tmp_path):
    bad = _entry()
    del bad["instructions"]
    with pytest.raises(FormatError, match=r"\[0\]\.instructions \(path_id 12\).*missing"):
        read_r2r(_write(tmp_path, [bad]))
    with pytest.raises(FormatError, match=r"\[1\].*unique"):
        read_r2r(_write(tmp_path, [_entry(), _entry()]))
    with pytest.raises(FormatError, match="root"):
        read_r2r(_write(tmp_path, {"a": 1}))


def test_reverie_errors(tmp_path):
    with pytest.raises(FormatError, match=r"\[0\]\.objId"):
        read_reverie(_write(tmp_path, [_entry(objId="3", id="x")]))
    with pytest.raises(FormatError, match=r"\[0\]\.id"):
        read_reverie(_write(tmp_path, [_entry()]))  # neither objId nor id
    with pytest.raises(FormatError, match=r"\[0\]\.instructions_l"):
        read_reverie(_write(tmp_path, [_entry(objId=3, id="x", instructions_l="no")]))


def test_bboxes_round_trip_and_keys(tmp_path):
    data = {
        (SCAN, "vp_with_underscore"): {3: BBoxEntry("cup", [12, 13], [[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]])},
        ("2azQ1b91cZZ", "v1"): {},
    }
    write_bboxes(tmp_path / "BBoxes.json", data)
    raw = json.loads((tmp_path / "BBoxes.json").read_text())
    assert set(raw) == {f"{SCAN}_vp_with_underscore", "2azQ1b91cZZ_v1"}
    assert raw[f"{SCAN}_vp_with_underscore"]["3"]["visible_pos"] == [12, 13]
    back = read_bboxes(tmp_path / "BBoxes.json")
    assert back == data
    first = (tmp_path / "BBoxes.json").read_bytes()
    write_bboxes(tmp_path / "again.json", back)
    assert (tmp_path / "again.json").read_bytes() == first


def test_bboxes_errors(tmp_path):
    with pytest.raises(FormatError, match="11-character"):
        read_bboxes(_write(tmp_path, {"short_vp": {}}, "BBoxes.json"))
    with pytest.raises(FormatError, match=r"17DRP5sb8fy_v\.x.*integer objId"):
        read_bboxes(_write(tmp_path, {f"{SCAN}_v": {"x": {}}}, "BBoxes.json"))
    with pytest.raises(FormatError, match=r"17DRP5sb8fy_v\.3\.visible_pos"):
        read_bboxes(_write(tmp_path, {f"{SCAN}_v": {"3": {"name": "a", "visible_pos": [1.5], "bbox2d": []}}},
                           "BBoxes.json"))
