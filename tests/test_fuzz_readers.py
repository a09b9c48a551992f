"""Fuzzing: every reader and CLI entry point on mutated valid inputs lets only the project's own errors escape.

Hypothesis mutates a small valid file of each format (byte flips, truncation, inserted bytes and hostile tokens:
non-UTF-8 bytes, 5000-digit and 309-digit integers, deep nesting, NaN, negative numbers). The run is
derandomised (same examples every time); ``make test`` runs a bounded number per reader, ``-m slow`` a longer
profile. A reader may raise :class:`FormatError` / :class:`InputError`; anything else is a bug.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import malformed_corpus as corpus
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from m3d2.errors import FormatError, InputError

HOSTILE = [b"\xff", b"\xe9", b"\x00", b"9" * 5000, corpus.HUGE_FLOAT_INT.encode(), b"[" * 3000, b"nan", b"-1",
           b"1e400", b"-0", b"#", b" ", b"\n", b'"', b"{", b"}", b"]", b",", b"null", b"true", b"0", b"3", b"99999999"]


def _valid_inputs() -> dict[str, tuple[str, bytes]]:
    """reader name -> (file name, valid bytes)."""
    from m3d2.io.images import encode_jpeg
    from m3d2.io.ply import HouseMesh, write_house_ply

    with tempfile.TemporaryDirectory() as tmp:
        mesh = HouseMesh(vertices=np.eye(3), normals=np.eye(3), uv=np.zeros((3, 2)),
                         colors=np.zeros((3, 3), dtype=np.uint8), faces=[[0, 1, 2]], material_id=[7],
                         segment_id=[0], category_id=[1])
        write_house_ply(Path(tmp) / "a.ply", mesh, binary=True)
        write_house_ply(Path(tmp) / "b.ply", mesh, binary=False)
        ply_bin, ply_ascii = (Path(tmp) / "a.ply").read_bytes(), (Path(tmp) / "b.ply").read_bytes()
        import cv2

        ok, png = cv2.imencode(".png", np.arange(12, dtype=np.uint16).reshape(3, 4))
    vp2 = corpus.VP[::-1]
    conn = [{"image_id": vp, "pose": [1.0, 0, 0, float(i), 0, 1, 0, 0, 0, 0, 1, 1.5, 0, 0, 0, 1], "included": True,
             "visible": [True, True], "unobstructed": [i != 0, i != 1], "height": 1.5}
            for i, vp in enumerate([corpus.VP, vp2])]
    r2r = [corpus.r2r_entry(), corpus.r2r_entry(path_id=2, distance=None, path=[corpus.VP])]
    reverie = [{**corpus.r2r_entry(), "objId": 3, "id": "1_3", "instructions_l": ["x"]},
               {k: v for k, v in corpus.r2r_entry(id="9_4").items() if k not in ("path_id", "distance")}]
    box = {"3": {"name": "chair", "visible_pos": [1, 2], "bbox2d": [[1, 2, 3, 4], [5, 6, 7, 8]]}}
    submission = [{"instr_id": "1_0", "trajectory": [[corpus.VP, 0.0, 0.0], [vp2, 1.5, 0.0]], "predObjId": 3}]
    return {
        "house": ("x.house", corpus.house_text().encode()),
        "conf": ("x.conf", corpus.conf_text().encode()),
        "ply_binary": ("x.ply", ply_bin),
        "ply_ascii": ("x.ply", ply_ascii),
        "connectivity": (f"{corpus.SCAN}_connectivity.json", json.dumps(conn).encode()),
        "scans_txt": ("scans.txt", f"{corpus.SCAN}\nbbbbbbbbbbb\n".encode()),
        "r2r": ("R2R_val_unseen.json", json.dumps(r2r).encode()),
        "reverie": ("REVERIE_test.json", json.dumps(reverie).encode()),
        "bboxes": ("BBoxes.json", json.dumps({f"{corpus.SCAN}_{corpus.VP}": box}).encode()),
        "bbox_file": (f"{corpus.SCAN}_{corpus.VP}.json", json.dumps({corpus.VP: box}).encode()),
        "submission": ("sub.json", json.dumps(submission).encode()),
        "depth": ("p_d1_0.png", png.tobytes()),
        "color": ("p_i1_0.jpg", encode_jpeg(np.zeros((8, 8, 3), dtype=np.uint8))),
    }


def _readers():
    from bsg.nav.submission import read_submission
    from m3d2.io import check, conf, connectivity, house, images, ply, tasks

    return {
        "house": house.read_house, "conf": conf.read_conf, "ply_binary": ply.read_house_ply,
        "ply_ascii": ply.read_house_ply, "connectivity": connectivity.read_connectivity,
        "scans_txt": connectivity.read_scans_txt, "r2r": tasks.read_r2r, "reverie": tasks.read_reverie,
        "bboxes": tasks.read_bboxes, "bbox_file": tasks.read_bbox_file,
        "submission": lambda p: read_submission(p, objects=True), "depth": images.read_depth,
        "color": lambda p: (images.read_color(p), check._verify_color(p)),
    }


VALID = _valid_inputs()


@st.composite
def mutated(draw, data: bytes) -> bytes:
    """``data`` with 1-3 mutations: a byte flip, a truncation, or a hostile token inserted / replacing bytes."""
    out = bytearray(data)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["flip", "truncate", "insert", "replace"]))
        pos = draw(st.integers(0, max(len(out) - 1, 0)))
        if kind == "flip" and out:
            out[pos] ^= 1 << draw(st.integers(0, 7))
        elif kind == "truncate":
            del out[pos:]
        else:
            token = draw(st.sampled_from(HOSTILE) | st.binary(min_size=1, max_size=8))
            width = draw(st.integers(0, 6)) if kind == "replace" else 0
            out[pos:pos + width] = token
    return bytes(out)


def _fuzz_file(path: Path, data: bytes, read, examples: int) -> None:
    """``read()`` after ``path`` is overwritten by each mutation of ``data``: only the project's one-line errors."""

    @settings(max_examples=examples, derandomize=True, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(mutated(data))
    def check(blob):
        path.write_bytes(blob)
        try:
            read()
        except (FormatError, InputError) as e:
            assert "\n" not in str(e)

    check()


def _fuzz_reader(name: str, examples: int) -> None:
    read = _readers()[name]
    file_name, data = VALID[name]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / file_name
        path.write_bytes(data)
        read(path)  # the seed itself is valid
        _fuzz_file(path, data, lambda: read(path), examples)


@pytest.mark.parametrize("name", sorted(VALID))
def test_readers_raise_only_format_errors(name):
    _fuzz_reader(name, examples=60)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(VALID))
def test_readers_raise_only_format_errors_long(name):
    _fuzz_reader(name, examples=3000)


def _fuzz_cli(tmp: Path, examples: int) -> None:
    """``m3d2 check`` on every mutated file and ``bsg eval-nav`` / ``bsg baseline`` on mutated task and
    submission files of a toy world: exit code 0, 1 or 2, never a traceback."""
    from bsg.cli import main as bsg
    from bsg.nav.toy import write_toy_world
    from m3d2.cli import main as m3d2

    world = tmp / "world"
    write_toy_world(world, n_scans=1, rows=2, cols=3, paths_per_split=2, seed=0)
    task = world / "tasks" / "R2R_val_unseen.json"
    sub = tmp / "sub.json"
    assert bsg(["baseline", "--agent", "shortest", "--dataset", "r2r", "--data", str(world), "-o", str(sub)]) == 0
    originals = {p: p.read_bytes() for p in (task, sub)}
    names = sorted(VALID)

    @settings(max_examples=examples, derandomize=True, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(st.sampled_from(names + ["task", "submission"]), st.data())
    def check(which, data):
        if which in ("task", "submission"):
            target = task if which == "task" else sub
            target.write_bytes(data.draw(mutated(originals[target])))
            code = bsg(["eval-nav", "--dataset", "r2r", "--data", str(world), "--preds", str(sub)])
            target.write_bytes(originals[target])
        else:
            file_name, valid = VALID[which]
            folder = tmp / "check"
            folder.mkdir(exist_ok=True)
            path = folder / file_name
            if which == "bbox_file":
                (folder / "BBox").mkdir(exist_ok=True)
                path = folder / "BBox" / file_name
            path.write_bytes(data.draw(mutated(valid)))
            code = m3d2(["check", str(path), "--quiet"]) if which != "submission" else 0
            path.unlink()
        assert code in (0, 1, 2)

    check()


def test_cli_entry_points_exit_cleanly(tmp_path, capsys):
    _fuzz_cli(tmp_path, examples=60)


@pytest.mark.slow
def test_cli_entry_points_exit_cleanly_long(tmp_path, capsys):
    _fuzz_cli(tmp_path, examples=2000)


# -- feature stores: one file of a valid store mutated, then the store opened and every key read ----------------------
STORE_FILES = {
    "pano": ("meta.json", "index.parquet", "features.npy", "angles.npy"),
    "bev": ("meta.json", "cell_centres.npy"),
    "objects": ("meta.json", "offsets.npy", "class_ids.npy"),
}


def _write_store(kind: str, root: Path) -> None:
    from bsg.features import ViewpointObjects, write_bev_store, write_object_store, write_pano_store

    keys = [("s", "a"), ("s", "b"), ("t", "c")]
    if kind == "pano":
        write_pano_store(root, keys, [np.ones((3, 18, 4))], np.zeros((3, 18, 2)), "float16", {"views": 18})
    elif kind == "bev":
        write_bev_store(root, keys, [np.ones((3, 4, 2))], np.zeros((4, 2)), "float32",
                        {"grid": {"bev_h": 2, "bev_w": 2}})
    else:
        items = [ViewpointObjects(np.ones((n, 3)), np.arange(n), np.zeros((n, 2)), np.full(n, -1)) for n in (2, 0, 1)]
        write_object_store(root, keys, items, "float32", {})


def _open_and_read(kind: str, root: Path) -> None:
    from bsg.features import BevStore, ObjectStore, PanoStore

    store = {"pano": PanoStore, "bev": BevStore, "objects": ObjectStore}[kind](root)
    for key in store.keys():
        np.asarray(store.get(*key)).sum()
        if kind == "pano":
            np.asarray(store.angles(*key)).sum()
        if kind == "objects":
            [np.asarray(a).sum() for a in store.objects(*key)]


def _fuzz_store(kind: str, name: str, examples: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "store"
        _write_store(kind, root)
        _open_and_read(kind, root)  # the seed itself is valid
        path = root / name
        _fuzz_file(path, path.read_bytes(), lambda: _open_and_read(kind, root), examples)


STORE_CASES = [(kind, name) for kind, names in STORE_FILES.items() for name in names]


@pytest.mark.parametrize(("kind", "name"), STORE_CASES)
def test_store_readers_raise_only_format_errors(kind, name):
    _fuzz_store(kind, name, examples=40)


@pytest.mark.slow
@pytest.mark.parametrize(("kind", "name"), STORE_CASES)
def test_store_readers_raise_only_format_errors_long(kind, name):
    _fuzz_store(kind, name, examples=2000)


def _fuzz_duet(examples: int) -> None:
    h5py = pytest.importorskip("h5py")
    from bsg.features import DuetPanoStore

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "duet.h5"
        with h5py.File(path, "w") as f:
            for vp in (corpus.VP, corpus.VP[::-1]):
                f[f"{corpus.SCAN}_{vp}"] = np.ones((36, 4), np.float32)
                f[f"{corpus.SCAN}_{vp}"].attrs["heading"] = 0.5

        def read():
            store = DuetPanoStore(path)
            for key in store.keys():
                store.get(*key).sum()
            store.close()

        read()  # the seed itself is valid
        _fuzz_file(path, path.read_bytes(), read, examples)


def test_duet_reader_raises_only_format_errors():
    _fuzz_duet(examples=60)


@pytest.mark.slow
def test_duet_reader_raises_only_format_errors_long():
    _fuzz_duet(examples=2000)
