"""``m3d2 show``: a PNG with the BEV and the six annotated images."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from m3d2.cli import main
from m3d2.errors import InputError
from m3d2.shards import ShardReader
from m3d2.shards.render import draw_camera_image, project_edges
from m3d2.shards.show import render_viewpoint


def test_show_writes_a_readable_picture(built, tmp_path, capsys):
    reader = ShardReader(built)
    scan, vp = reader.keys(min_boxes=1)[0]
    out = tmp_path / "vp.png"
    assert main(["show", str(built), "--scan", scan, "--viewpoint", vp, "-o", str(out)]) == 0
    img = cv2.imread(str(out))
    assert img is not None and img.shape[1] > 1200 and img.shape[0] > 500
    assert img.std() > 20  # not blank
    png, chosen = render_viewpoint(built, scan)  # default: the scan's viewpoint with the most boxes
    most = max((len(reader.sample(s, v, images=False).boxes), v) for s, v in reader.keys() if s == scan)
    assert chosen == most[1] and png[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(InputError, match="not a viewpoint"):
        render_viewpoint(built, scan, "nope")


def test_outlines_are_drawn_where_the_box_projects(built):
    reader = ShardReader(built)
    scan, vp = reader.keys(min_boxes=1)[0]
    s = reader.sample(scan, vp)
    k = next(k for k in range(6) if (s.visible_cams >> k & 1).any())
    seen = (s.visible_cams >> k & 1).astype(bool)
    blank = np.zeros_like(s.images[k])
    drawn = draw_camera_image(blank, s.K[k], s.cam2ego[k], s.boxes[seen], s.class_ids[seen], seen[seen])
    scale = drawn.shape[1] // blank.shape[1]
    assert drawn.any(axis=2).sum() > 50
    segs = project_edges(np.diag([scale, scale, 1.0]) @ s.K[k], s.cam2ego[k], s.boxes[seen][:1])[0]
    ends = segs.reshape(-1, 2)
    inside = ends[(ends[:, 0] >= 1) & (ends[:, 0] < drawn.shape[1] - 1) & (ends[:, 1] >= 1)
                  & (ends[:, 1] < drawn.shape[0] - 1)]
    for u, v in inside:
        assert drawn[int(v) - 1:int(v) + 2, int(u) - 1:int(u) + 2].any()
