"""Dense auxiliary supervision (perspective head on the camera features, centre-cell head on the BEV): targets
from the 3D boxes, heads used in training only."""

import numpy as np
import torch

from bsg.det.bev_aux import bev_targets
from bsg.det.config import load_config
from bsg.det.data import build_dataset, collate
from bsg.det.losses import build_criterion, weighted_total
from bsg.det.model import build_model
from bsg.det.perspective import perspective_targets
from bsg.det.toy import ToyReader, horizontal_rig


def test_perspective_targets_hand_case():
    """A 1 m cube 3 m straight ahead of camera 0 of the toy rig (80 x 64, fx = 67.2): its 2D extent and depth."""
    K, cam2ego = horizontal_rig(80, 64)
    box = np.array([[3.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0]])
    cls, depth = perspective_targets(box, np.array([5]), K, cam2ego, (64, 80), (8, 10), 17)
    assert cls.shape == (6, 17, 8, 10) and depth.shape == (6, 8, 10)
    assert cls[1:].sum() == 0 and np.isinf(depth[1:]).all()  # only camera 0 sees the centre
    # nearest face at 2.5 m spans 67.2 * 0.5 / 2.5 = 13.44 px either side of the principal point (40, 32):
    # cells with centres at 8 px spacing from 4: columns 4, 5 (u = 36, 44) ... u in [26.56, 53.44] -> 3..6
    expected = np.zeros((8, 10), dtype=bool)
    expected[2:6, 3:7] = True
    np.testing.assert_array_equal(cls[0, 5] > 0, expected)
    assert cls[0].sum() == expected.sum()  # one class only
    np.testing.assert_allclose(depth[0][expected], 3.0)
    behind = perspective_targets(box * [-1, 1, 1, 1, 1, 1, 1], np.array([5]), K, cam2ego, (64, 80), (8, 10), 17)
    assert behind[0][0].sum() == 0 and behind[0][3].sum() > 0  # camera 3 looks along -x


def test_perspective_head_trains_the_backbone_only_in_training_mode():
    cfg = load_config("det_tiny", ["model.perspective_aux=true"])
    reader = ToyReader({"train": 2}, image_size=(48, 64))
    batch = collate([build_dataset(cfg, reader, reader.keys("train"), train=True)[i] for i in range(2)])
    model = build_model(cfg)
    criterion, weights = build_criterion(cfg)
    out = model(batch["K"], batch["cam2ego"], images=batch["images"])
    assert out["persp_logits"].shape[:3] == (2, 6, 17) and out["persp_depth"].shape[:2] == (2, 6)
    terms = criterion(out, batch["targets"])
    assert terms["loss_persp_cls"] > 0 and terms["loss_persp_depth"] > 0
    weighted_total(terms, weights).backward()
    assert model.perspective.cls.weight.grad.abs().sum() > 0
    assert model.backbone.proj.weight.grad.abs().sum() > 0
    model.eval()
    assert "persp_logits" not in model(batch["K"], batch["cam2ego"], images=batch["images"])


def test_bev_targets_hand_case():
    boxes = torch.tensor(
        [[0.1, 0.2, 0, 1, 1, 1, 0], [4.9, -4.9, 0, 1, 1, 1, 0], [6.0, 0, 0, 1, 1, 1, 0], [0.3, 0.0, 1, 1, 1, 1, 0]],
        dtype=torch.float64,
    )
    cls, codes, has = bev_targets(boxes, torch.tensor([3, 5, 1, 8]), (11, 11), (-5.0, 5.0), (-5.0, 5.0), 17, "sincos")
    assert has.nonzero().flatten().tolist() == [10, 60]  # (col 10, row 0) and the centre cell; x = 6 is outside
    assert cls.nonzero().tolist() == [[10, 5], [60, 3], [60, 8]]  # two classes share the centre cell
    cell = 10 / 11
    np.testing.assert_allclose(codes[10, :2].numpy(), [4.9 - (-5 + 10.5 * cell), -4.9 - (-5 + 0.5 * cell)], rtol=1e-5)
    np.testing.assert_allclose(codes[60].numpy(), [0.3, 0.0, 1, 0, 0, 0, 0, 1], atol=1e-6)  # the cell's last box
    assert codes[~has].abs().sum() == 0


def test_bev_aux_head_is_trained_and_changes_no_prediction():
    reader = ToyReader({"train": 2}, image_size=(48, 64))
    cfg = load_config("det_tiny", ["model.bev_aux=true"])
    batch = collate([build_dataset(cfg, reader, reader.keys("train"))[i] for i in range(2)])
    torch.manual_seed(0)
    model = build_model(cfg)
    criterion, weights = build_criterion(cfg)
    out = model(batch["K"], batch["cam2ego"], images=batch["images"])
    terms = criterion(out, batch["targets"])
    assert terms["loss_bev_cls"] > 0 and terms["loss_bev_box"] > 0
    weighted_total(terms, weights).backward()
    assert model.bev_aux.out.weight.grad.abs().sum() > 0
    torch.manual_seed(0)
    plain = build_model(load_config("det_tiny")).eval()
    plain.load_state_dict({k: v for k, v in model.state_dict().items() if not k.startswith("bev_aux.")})
    model.eval()
    with torch.no_grad():
        a = model(batch["K"], batch["cam2ego"], images=batch["images"])
        b = plain(batch["K"], batch["cam2ego"], images=batch["images"])
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
