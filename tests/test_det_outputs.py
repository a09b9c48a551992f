"""Outputs of a trained detector: the predictions table, the BEV feature store, the show-det picture."""

import argparse

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from eval_fixtures import write_build
from torch.utils.data import DataLoader

from bsg.det import render
from bsg.det.boxes import encode_boxes
from bsg.det.checkpoint import load_model
from bsg.det.config import load_config, to_dict
from bsg.det.data import DetectionDataset, collate
from bsg.det.engine import train
from bsg.det.model import build_model
from bsg.det.postprocess import Detections, postprocess
from bsg.det.predict import predict, predictions_table, write_predictions
from bsg.det.toy import ToyReader
from bsg.features import BevStore
from bsg.runtime.checkpoint import save_checkpoint
from bsg.writers.bev import extract
from m3d2.annotations import class_names
from m3d2.errors import InputError
from m3d2.eval import predictions as m3d2_predictions
from m3d2.eval.ground_truth import load_ground_truth
from m3d2.geometry import project_points
from m3d2.shards.render import project_edges


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("run")
    reader = ToyReader({"train": 4, "val_unseen": 3}, image_size=(48, 64))
    train(load_config("det_tiny", ["train.max_steps=3"]), reader, out, progress=False, echo=lambda s: None)
    return reader, out / "best.pt"


def loader_of(reader, cfg, keys):
    return DataLoader(DetectionDataset(reader, keys, cfg.data.image_size, cfg.model.yaw_code), 2, collate_fn=collate)


def test_predictions_table(trained, tmp_path):
    reader, ckpt = trained
    model, cfg = load_model(ckpt)
    keys = reader.keys("val_unseen")
    results = predict(model, loader_of(reader, cfg, keys), torch.device("cpu"), 5, cfg.model.yaw_code, progress=False)
    table = predictions_table(results)
    assert table.column_names == ["scan", "viewpoint", "class_name", "score", "cx", "cy", "cz", "dx", "dy", "dz", "yaw"]
    assert table.schema.equals(m3d2_predictions.PREDICTION_SCHEMA, check_metadata=True)
    assert table.num_rows == 5 * len(keys)
    assert set(table["class_name"].to_pylist()) <= set(class_names())
    d = table.to_pydict()
    assert all(a >= b for a, b in zip(d["dx"], d["dy"])) and all(-np.pi / 2 <= y < np.pi / 2 for y in d["yaw"])
    write_predictions(table, tmp_path / "a.parquet")
    write_predictions(predictions_table(list(reversed(results))), tmp_path / "b.parquet")
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()  # order-independent bytes
    assert pq.read_table(tmp_path / "a.parquet").equals(table)
    assert predictions_table(results, min_score=1.1).num_rows == 0


def hand_made_results() -> list:
    """Detections of three viewpoints (one with none), classes by id, canonical boxes."""
    boxes = np.array([[1.0, 2.0, -0.5, 1.2, 0.6, 0.8, 0.3], [-2.0, 0.5, 0.0, 0.9, 0.4, 1.5, -1.0],
                      [0.5, -1.5, 0.2, 2.0, 1.0, 0.7, 1.2]])  # fmt: skip
    return [
        (("scanB", "vp1"), Detections(np.array([0.9, 0.2]), np.array([4, 7]), boxes[:2])),
        (("scanA", "vp0"), Detections(np.array([0.75]), np.array([2]), boxes[2:])),
        (("scanA", "vp2"), Detections(np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 7)))),
    ]


@pytest.mark.parametrize("min_score", [0.0, 0.5, 1.1])
def test_bsg_predictions_are_m3d2s_schema_and_bytes(tmp_path, min_score):
    """bsg predict writes exactly m3d2's prediction table: its schema, the bytes m3d2's writer gives, and a file
    ``m3d2 eval`` reads back unchanged."""
    results = hand_made_results()
    write_predictions(predictions_table(results, min_score), tmp_path / "bsg.parquet")
    written = pq.read_table(tmp_path / "bsg.parquet")
    assert written.schema.equals(m3d2_predictions.PREDICTION_SCHEMA, check_metadata=True)
    d = written.to_pydict()
    boxes = np.stack([d[c] for c in m3d2_predictions.BOX_COLUMNS], 1).reshape(-1, 7)
    same = m3d2_predictions.predictions_table(d["scan"], d["viewpoint"], d["class_name"], d["score"], boxes)
    m3d2_predictions.write_predictions(same, tmp_path / "m3d2.parquet")
    assert (tmp_path / "bsg.parquet").read_bytes() == (tmp_path / "m3d2.parquet").read_bytes()
    root = write_build(tmp_path / "build", [("val_unseen", s, v) for (s, v), _ in results], [])
    preds = m3d2_predictions.load_predictions(tmp_path / "bsg.parquet", load_ground_truth(root, "val_unseen"))
    kept = [(k, det.scores[i], det.boxes[i]) for k, det in sorted(results) for i in range(len(det.scores))
            if det.scores[i] >= min_score]  # fmt: skip
    assert len(preds) == len(kept)
    assert [(s, v) for s, v in zip(preds.scan, preds.viewpoint)] == [k for k, _, _ in kept]
    np.testing.assert_array_equal(preds.score, [score for _, score, _ in kept])
    np.testing.assert_allclose(preds.boxes, np.array([b for _, _, b in kept]).reshape(-1, 7), atol=1e-12)


def test_sincos2_checkpoint_decodes_with_its_yaw_code(tmp_path):
    """The yaw code comes from the checkpoint's config: a sincos2 model's head output decodes to the right yaw
    with it, to a wrong one as sincos, and postprocess / predict without one raise instead of guessing."""
    cfg = load_config("det_tiny", ["model.yaw_code=sincos2"])
    save_checkpoint(tmp_path / "m.pt", kind="det", config=to_dict(cfg), model=build_model(cfg).state_dict())
    model, loaded = load_model(tmp_path / "m.pt")
    assert loaded.model.yaw_code == "sincos2"
    box = torch.tensor([[0.5, -1.5, 0.2, 2.0, 1.0, 0.7, 1.2]], dtype=torch.float64)
    codes = torch.zeros(1, 3, 8)
    codes[0, 1] = encode_boxes(box, "sincos2")[0].float()  # (sin 2.4, cos 2.4)
    logits = torch.full((1, 3, 17), -8.0)
    logits[0, 1, 5] = 8.0
    with pytest.raises(TypeError, match="yaw_code"):
        postprocess(logits, codes, 1)
    with pytest.raises(TypeError, match="yaw_code"):
        predict(model, [], torch.device("cpu"), 1, progress=False)
    det = postprocess(logits, codes, 1, loaded.model.yaw_code)[0]
    assert det.labels.tolist() == [5]
    np.testing.assert_allclose(det.boxes, box.numpy(), atol=1e-5)
    wrong = postprocess(logits, codes, 1, "sincos")[0].boxes[0, 6]  # 2.4 rad, canonical 2.4 - pi
    assert abs(wrong - 1.2) > 1.0


@pytest.mark.parametrize("float16", [False, True])
def test_bev_store_round_trip(trained, tmp_path, float16):
    reader, ckpt = trained
    model, cfg = load_model(ckpt)
    keys = reader.keys()
    extract(
        model,
        cfg,
        reader,
        keys,
        tmp_path,
        float16=float16,
        batch_size=3,
        workers=0,
        device="cpu",
        ckpt=str(ckpt),
        progress=False,
    )
    store = BevStore(tmp_path)
    assert len(store) == len(keys) and set(store.keys()) == set(keys)
    assert store.features.dtype == (np.float16 if float16 else np.float32)
    assert isinstance(store.features, np.memmap)
    q, d = 121, cfg.model.embed_dim
    assert store.meta["bytes_per_viewpoint"] == q * d * (2 if float16 else 4)
    np.testing.assert_allclose(store.cell_centres, model.encoder.cell_centres.numpy())
    batch = collate([DetectionDataset(reader, [keys[4]], cfg.data.image_size, cfg.model.yaw_code)[0]])
    with torch.no_grad():
        expected = model.encode_bev(batch["K"], batch["cam2ego"], images=batch["images"])[0].numpy()
    tol = 2e-3 * np.abs(expected).max() if float16 else 1e-5
    np.testing.assert_allclose(store[keys[4]].astype(np.float32), expected, atol=tol)
    with pytest.raises(InputError, match="no BEV features"):
        store["nope", "nope"]
    with pytest.raises(InputError, match="not a BEV store"):
        BevStore(tmp_path / "missing")


def test_box_edges_match_project_points():
    reader = ToyReader({"train": 1}, image_size=(48, 64))
    box = np.array([[3.0, 0.2, -0.3, 1.0, 0.6, 0.8, 0.4]])
    segments = project_edges(reader.K[0], reader.cam2ego[0], box)[0]
    assert len(segments) == 12
    from m3d2.geometry import box_corners

    uv, _ = project_points(reader.K[0], reader.cam2ego[0], box_corners(box)[0])
    np.testing.assert_allclose(segments[0], uv[[0, 1]], atol=1e-9)
    assert len(project_edges(reader.K[3], reader.cam2ego[3], box)[0]) == 0  # behind camera 3


def test_show_det_from_predictions_and_checkpoint(trained, tmp_path):
    reader, ckpt = trained
    model, cfg = load_model(ckpt)
    scan, vp = reader.keys("val_unseen")[0]
    results = predict(
        model, loader_of(reader, cfg, [(scan, vp)]), torch.device("cpu"), 5, cfg.model.yaw_code, progress=False
    )
    write_predictions(predictions_table(results), tmp_path / "p.parquet")
    for source in ({"preds": str(tmp_path / "p.parquet"), "ckpt": None}, {"ckpt": str(ckpt), "preds": None}):
        args = argparse.Namespace(
            shards="toy", scan=scan, viewpoint=vp, min_score=0.0, out=str(tmp_path / "o.png"), **source
        )
        assert render.run(args, reader=reader) == 0
        image = render.plt.imread(tmp_path / "o.png")
        assert image.shape[0] > 300 and image.shape[1] > 1000
    with pytest.raises(InputError, match="not in"):
        render.run(
            argparse.Namespace(shards="toy", scan="x", viewpoint="y", min_score=0.0, out="z", ckpt=None, preds=None),
            reader=reader,
        )


def test_prior_baseline_hand_case():
    from bsg.det.baseline import fit_prior

    boxes = np.array([[1.2, 0.3, -1.0, 1.0, 0.5, 0.8, 0.3], [1.8, 0.5, -0.8, 2.0, 0.7, 0.6, 0.0],
                      [-3.5, 2.5, 0.0, 0.4, 0.4, 0.4, 0.0]])  # fmt: skip
    det = fit_prior(boxes, np.array([2, 2, 5]), num_viewpoints=4, cell=1.0)
    assert det.labels.tolist() == [2, 5]
    np.testing.assert_allclose(det.scores, [0.5, 0.25])
    np.testing.assert_allclose(det.boxes[0], [1.5, 0.4, -0.9, 1.5, 0.6, 0.7, 0.0])


def test_show_det_figure_fits_every_box_and_has_a_legend():
    from types import SimpleNamespace

    far = np.array([[6.0, 0.0, 0.0, 2.0, 1.0, 1.0, 0.0]])  # reaches x = 7 m, beyond the 5 m detector range
    assert render.bev_extent([far, np.zeros((0, 7))], 5.0) == pytest.approx(7.5)
    assert render.bev_extent([np.zeros((0, 7))], 5.0) == pytest.approx(5.5)
    cam2ego = np.stack([np.eye(4)] * 6)
    sample = SimpleNamespace(scan="s", viewpoint="v", boxes=far, class_ids=np.array([0]), cam2ego=cam2ego,
                             K=np.stack([np.diag([10.0, 10.0, 1.0])] * 6), images=np.zeros((6, 8, 10, 3), np.uint8))
    fig = render.draw(sample, far + [0, 0.5, 0, 0, 0, 0, 0], np.array([7]), np.array([0.75]))
    bev = fig.axes[0]
    assert bev.get_xlim() == pytest.approx((-7.5, 7.5))
    legend = [t.get_text() for t in bev.get_legend().get_texts()]
    assert legend[:2] == ["chair", "sofa"] and "ground truth" in legend
    assert [ax.get_title() for ax in fig.axes[1:]] == [f"i1_{k}" for k in range(6)]  # the names m3d2 show uses
    render.plt.close(fig)
