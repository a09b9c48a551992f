"""Outputs of a trained detector: the predictions table, the BEV feature store, the show-det picture."""

import argparse

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from torch.utils.data import DataLoader

from bsg.det import render
from bsg.det.checkpoint import load_model
from bsg.det.config import load_config
from bsg.det.data import DetectionDataset, collate
from bsg.det.engine import train
from bsg.det.extract import extract
from bsg.det.predict import predict, predictions_table, write_predictions
from bsg.det.toy import ToyReader
from bsg.features import BevStore
from m3d2.annotations import class_names
from m3d2.errors import InputError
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
    return DataLoader(DetectionDataset(reader, keys, cfg.data.image_size), 2, collate_fn=collate)


def test_predictions_table(trained, tmp_path):
    reader, ckpt = trained
    model, cfg = load_model(ckpt)
    keys = reader.keys("val_unseen")
    results = predict(model, loader_of(reader, cfg, keys), torch.device("cpu"), topk=5, progress=False)
    table = predictions_table(results)
    assert table.column_names == ["scan", "viewpoint", "class_name", "score", "cx", "cy", "cz", "dx", "dy", "dz", "yaw"]
    assert table.num_rows == 5 * len(keys)
    assert set(table["class_name"].to_pylist()) <= set(class_names())
    d = table.to_pydict()
    assert all(a >= b for a, b in zip(d["dx"], d["dy"])) and all(-np.pi / 2 <= y < np.pi / 2 for y in d["yaw"])
    write_predictions(table, tmp_path / "a.parquet")
    write_predictions(predictions_table(list(reversed(results))), tmp_path / "b.parquet")
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()  # order-independent bytes
    assert pq.read_table(tmp_path / "a.parquet").equals(table)
    assert predictions_table(results, min_score=1.1).num_rows == 0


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
    batch = collate([DetectionDataset(reader, [keys[4]], cfg.data.image_size)[0]])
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
    results = predict(model, loader_of(reader, cfg, [(scan, vp)]), torch.device("cpu"), topk=5, progress=False)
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
