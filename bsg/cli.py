"""The ``bsg`` command line."""

from __future__ import annotations

from m3d2.commands import dispatch

COMMANDS = {
    "make-r4r": ("bsg.nav.r4r", "generate R4R from R2R by joining same-scan paths (published rule)"),
    "baseline": ("bsg.nav.baselines", "run a baseline agent (stop, random, shortest, forward) and write a submission"),
    "eval-nav": ("bsg.nav.evaluate", "score a navigation submission (NE, SR, OSR, SPL, TL, nDTW, SDTW, CLS, RGS)"),
    "show-episode": ("bsg.nav.render", "draw the nav graph with a reference and a predicted path (PNG)"),
    "train-det": ("bsg.det.train", "train the BEV detector on Matterport3D^2 shards"),
    "predict": ("bsg.det.predict", "write detections for a split in the m3d2 predictions table format"),
    "extract-bev": ("bsg.writers.bev", "write the BEV feature store of a trained detector"),
    "det-table": ("bsg.experiments.det_table_cli",
                  "detector ablation table: train, eval, extract variants (view, Z, targets)"),
    "extract-pano": ("bsg.writers.pano", "write the panoramic store: 18 raw views per viewpoint, pooled backbone"),
    "gt-bev": ("bsg.writers.gt_bev", "write a BEV store from the build's ground-truth boxes (perfect-detection input)"),
    "extract-objects": ("bsg.writers.objects", "write the object store: box-pooled features of visible objects"),
    "show-det": ("bsg.det.render", "draw predicted and ground-truth boxes in BEV and on the images (PNG)"),
    "pretrain": ("bsg.navigator.pretrain_cli", "pretrain the BSG navigator (MLM, MRC, SAP-PM, OG) on expert paths"),
    "train-nav": ("bsg.navigator.train", "finetune the BSG navigator (teacher + student forcing) from feature stores"),
    "navigate": ("bsg.navigator.navigate", "run a trained navigator on a split and write the official submission"),
    "ablate": ("bsg.experiments.cli", "the paper's navigation ablations (Tables 4-10): seeds, spread, paper rows"),
    "show-nav": ("bsg.navigator.render", "draw the navigator's decisions step by step: map, grid scores, choice (PNG)"),
}


def main(argv=None) -> int:
    return dispatch("bsg", "BEV Scene Graph for vision-language navigation.", COMMANDS, argv)


if __name__ == "__main__":
    raise SystemExit(main())
