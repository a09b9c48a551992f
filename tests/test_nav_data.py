"""Episodes: one per instruction, keyed and validated against the world's graphs and BBoxes.json."""

import json

import pytest

from bsg.nav.baselines import run_baseline
from bsg.nav.data import Episode, load_episodes, load_references, shuffle_instructions
from bsg.nav.evaluate import evaluate_file
from bsg.nav.submission import write_submission
from bsg.nav.toy import LINE_SCAN, write_line_world, write_toy_world
from bsg.nav.world import NavWorld
from m3d2.errors import FormatError, InputError


@pytest.fixture
def line(tmp_path):
    write_line_world(tmp_path)
    return tmp_path


def _rewrite(path, mutate):
    data = json.loads(path.read_text())
    mutate(data)
    path.write_text(json.dumps(data))


def test_r2r_and_reverie_episodes(line):
    world = NavWorld(line)
    eps = load_episodes(world, "r2r", "val_seen")
    assert [e.instr_id for e in eps] == ["0_0", "0_1"]
    assert eps[1].instruction == "go on" and eps[0].path == ("v0", "v1", "v2", "v3") and eps[0].goal == "v3"
    (rev,) = load_episodes(world, "REVERIE", "val_seen")
    assert rev.instr_id == "1_7_0" and rev.obj_id == 7
    assert rev.goal_viewpoints == {"v3", "v4"}  # v5 lists the lamp with no visible_pos: not a goal
    assert world.visible_objects(LINE_SCAN, "v1") == [8] and world.visible_objects(LINE_SCAN, "v0") == []


def test_unknown_scan_viewpoint_and_jump_name_the_entry(line):
    world_file = line / "tasks" / "R2R_val_seen.json"

    def check(mutate, match):
        original = world_file.read_text()
        _rewrite(world_file, mutate)
        with pytest.raises(FormatError, match=match) as e:
            load_episodes(NavWorld(line), "r2r", "val_seen")
        assert "R2R_val_seen.json" in str(e.value)
        world_file.write_text(original)

    check(lambda d: d[0].update(scan="nope0000000"), r"\[0\]\.scan \(path_id 0\).*nope0000000_connectivity")
    check(lambda d: d[0]["path"].__setitem__(2, "ghost"), r"\[0\]\.path\[2\] \(path_id 0\).*included viewpoint")
    check(lambda d: d[0].update(path=["v0", "v2"]), r"\[0\]\.path\[1\].*neighbour of v0")


def test_reverie_target_must_be_visible(line):
    _rewrite(line / "tasks" / "REVERIE_val_seen.json", lambda d: d[0].update(objId=99))
    with pytest.raises(FormatError, match=r"\[0\]\.objId \(path_id 1\).*BBoxes.json"):
        load_episodes(NavWorld(line), "reverie", "val_seen")


def test_missing_files_and_bad_names(tmp_path, line):
    with pytest.raises(InputError, match="no connectivity folder"):
        NavWorld(tmp_path / "empty")
    world = NavWorld(line)
    with pytest.raises(InputError, match="R4R_val_seen.json"):
        load_episodes(world, "r4r", "val_seen")
    with pytest.raises(InputError, match="unknown dataset 'cvdn'"):
        load_episodes(world, "cvdn", "val_seen")
    with pytest.raises(InputError, match="unknown split 'dev'"):
        load_episodes(world, "r2r", "dev")


def test_test_split_has_no_goal(tmp_path):
    write_toy_world(tmp_path, n_scans=1, paths_per_split=2, splits=("test",))
    world = NavWorld(tmp_path)
    eps = load_episodes(world, "r2r", "test")
    assert len(eps) == 6 and all(len(e.path) == 1 and not e.has_goal for e in eps)
    with pytest.raises(InputError, match="no reference path"):
        _ = eps[0].goal
    assert not any(e.has_goal for e in load_episodes(world, "reverie", "test"))


def test_the_test_split_is_scored_against_answers_and_refused_without_them(tmp_path):
    """Navigation reads tasks/ (starts only); scoring reads answers/, which must describe the same instructions."""
    write_toy_world(tmp_path, n_scans=1, paths_per_split=2, splits=("val_unseen", "test"))
    world = NavWorld(tmp_path)
    hidden, full = load_episodes(world, "r2r", "test"), load_references(world, "r2r", "test")
    assert [e.instr_id for e in full] == [e.instr_id for e in hidden] and all(e.has_goal for e in full)
    assert [e.start for e in full] == [e.start for e in hidden] and all(len(e.path) >= 4 for e in full)
    assert load_references(world, "r2r", "val_unseen") == load_episodes(world, "r2r", "val_unseen")
    for dataset in ("r2r", "reverie"):
        sub = tmp_path / f"{dataset}.json"
        entries = run_baseline(tmp_path, "forward", dataset, "test")
        write_submission(sub, entries)
        summary, rows = evaluate_file(tmp_path, dataset, "test", sub)
        assert len(rows) == len(entries) and 0 <= summary["sr"] <= 1 and summary["tl"] > 0
    answers = world.paths.answer("R2R", "test")
    original = answers.read_text()
    _rewrite(answers, lambda d: d[1]["instructions"].__setitem__(0, "another instruction"))
    with pytest.raises(FormatError, match=r"answers/R2R_test.json: field 'instruction 3 \(\d+_0\)'.*R2R_test.json's"):
        load_references(NavWorld(tmp_path), "r2r", "test")
    answers.write_text(original)
    _rewrite(answers, lambda d: d.pop())
    with pytest.raises(FormatError, match="answers/R2R_test.json.*the 6 instructions of R2R_test.json"):
        load_references(NavWorld(tmp_path), "r2r", "test")
    answers.unlink()
    with pytest.raises(InputError, match="R2R_test.json: the test split hides its reference paths .*m3d2 synth"):
        evaluate_file(tmp_path, "r2r", "test", tmp_path / "r2r.json")


def _episode(scan, item, j, path, obj_id=None, has_goal=True):
    """An episode of item ``item`` (R2R id ``<item>_<j>``, REVERIE ``<item>_<obj>_<j>``) whose text names it."""
    instr_id = f"{item}_{j}" if obj_id is None else f"{item}_{obj_id}_{j}"
    return Episode(instr_id=instr_id, scan=scan, path=tuple(path), heading=0.5, instruction=f"text {item}.{j}",
                   path_id=item, has_goal=has_goal, obj_id=obj_id)  # fmt: skip


def _donor(ep):
    """(item, j) of the instruction an episode reads (the texts above name their item and index)."""
    item, j = ep.instruction.split()[1].split(".")
    return int(item), int(j)


def test_shuffled_instructions_come_from_another_path_of_the_scan_with_another_goal():
    # scan A: items 0 and 1 share their goal g, items 2-5 end elsewhere; item 5 has two instructions, the others three
    eps = [_episode("A", i, j, ["s", "g" if i < 2 else f"g{i}"]) for i in range(6) for j in range(2 if i == 5 else 3)]
    items = {e.path_id: e for e in eps}
    out = shuffle_instructions(eps, seed=0)
    kept = [(e.instr_id, e.scan, e.path, e.heading) for e in eps]
    assert [(e.instr_id, e.scan, e.path, e.heading) for e in out] == kept
    donors = {}
    for ep, new in zip(eps, out):
        item, j = _donor(new)
        donors.setdefault(ep.path_id, set()).add(item)
        assert item != ep.path_id and items[item].path[-1] != ep.path[-1]  # another path, another goal
        assert j == int(ep.instr_id.split("_")[-1]) % (2 if item == 5 else 3)  # instruction j, or j mod its count
    assert all(len(d) == 1 for d in donors.values())  # an item reads one other item's instructions
    assert sorted(next(iter(d)) for d in donors.values()) == list(range(6))  # a permutation of the items
    assert shuffle_instructions(eps, seed=0) == out  # seeded
    assert len({tuple(e.instruction for e in shuffle_instructions(eps, seed=s)) for s in range(5)}) > 1


def test_shuffled_instructions_on_reverie_test_and_single_path_scans():
    # REVERIE: the goal is the target object, whatever the path's end; items 0 and 1 target object 7
    eps = [_episode("A", i, 0, ["s", f"v{i}"], obj_id=7 if i < 2 else i) for i in range(4)]
    out = shuffle_instructions(eps)
    assert all(eps[_donor(n)[0]].obj_id != e.obj_id for e, n in zip(eps, out))
    # a hidden test split (start only): another path of the scan
    eps = [_episode("A", i, 0, ["s"], has_goal=False) for i in range(3)]
    assert all(_donor(n)[0] != e.path_id for e, n in zip(eps, shuffle_instructions(eps)))
    # scans B and C have one path each: they take each other's; scan A keeps its own
    eps = [_episode("A", i, 0, ["s", f"g{i}"]) for i in range(3)] + [_episode("B", 3, 0, ["s", "g"]),
                                                                      _episode("C", 4, 0, ["s", "g"])]  # fmt: skip
    donors = [_donor(n)[0] for n in shuffle_instructions(eps)]
    assert all(d in (0, 1, 2) and d != i for i, d in enumerate(donors[:3])) and donors[3:] == [4, 3]
    with pytest.raises(InputError, match="cannot shuffle the instructions: 1 path"):
        shuffle_instructions([_episode("A", 0, 0, ["s", "g"])])
