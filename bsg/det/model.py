"""The BEV detector: six camera images -> backbone features -> BEV features B -> 3D boxes.

Inputs per viewpoint are the six horizontal cameras (m3d2 shards): images, intrinsics ``K`` for the image
size fed to the network and ``cam2ego`` (OpenCV camera -> ego frame). Outputs are in the ego frame, metres.
The view transformer (``model.view_transformer``) is BEVFormer's voxel sampling (:mod:`bsg.det.encoder`, the
paper's model), LSS's depth lift-splat (:mod:`bsg.det.lss`) or BEVDepth's (:mod:`bsg.det.bevdepth`, LSS with
a camera-aware depth net); backbone, head and everything after the BEV
features are the same for both.
"""

from __future__ import annotations

import torch
from torch import nn

from bsg.det.backbone import PIXEL_MEAN, PIXEL_STD, build_backbone
from bsg.det.bev_aux import BevAuxHead
from bsg.det.bevdepth import BEVDepthEncoder
from bsg.det.encoder import BEVEncoder
from bsg.det.head import DetectionHead
from bsg.det.lss import LSSEncoder
from bsg.det.perspective import DepthAuxHead, PerspectiveHead


class BEVDetector(nn.Module):
    def __init__(
        self,
        backbone: nn.Module,
        encoder: BEVEncoder | LSSEncoder,
        head: DetectionHead,
        perspective: PerspectiveHead | None = None,
        bev_aux: BevAuxHead | None = None,
        depth_aux: DepthAuxHead | None = None,
    ):
        super().__init__()
        self.backbone, self.encoder, self.head = backbone, encoder, head
        self.perspective, self.bev_aux, self.depth_aux = perspective, bev_aux, depth_aux  # None: no parameters
        self.register_buffer("pixel_mean", torch.tensor(PIXEL_MEAN).view(1, 3, 1, 1) * 255, persistent=False)
        self.register_buffer("pixel_std", torch.tensor(PIXEL_STD).view(1, 3, 1, 1) * 255, persistent=False)

    def forward(self, K, cam2ego, images=None, features=None, image_hw=None) -> dict[str, torch.Tensor]:
        """K (B, N, 3, 3), cam2ego (B, N, 4, 4), and either ``images`` (B, N, 3, H, W) RGB in [0, 255]
        (uint8 or float) or precomputed ``features`` (B, N, C, Hf, Wf) with ``image_hw`` = (H, W) of the
        images K refers to.

        Returns ``logits`` (L, B, Q, 17) and ``codes`` (L, B, Q, 8) for the L decoder layers (the last is
        the prediction), and ``bev`` (B, bev_h * bev_w, D); with the LSS or BEVDepth view transformer also
        ``depth_probs`` (B, N, D_bins, Hf, Wf), each camera cell's depth distribution over ``encoder.depth_bins``
        (metres); in training mode with a perspective head also ``persp_logits`` (B, N, 17, Hf, Wf) and ``persp_depth``
        (B, N, Hf, Wf) on the camera feature maps, with a BEV-cell head ``bev_logits`` (B, bev_h * bev_w, 17)
        and ``bev_codes`` (B, bev_h * bev_w, 8), with a dense depth head (BEVFormer only) ``depth_probs``.
        """
        feats, image_hw = self.camera_features(images, features, image_hw)
        bev, view_out = self.view_transform(feats, K, cam2ego, image_hw)
        cameras = (feats, K, cam2ego, image_hw) if self.head.image_attention else None
        out = {**self.head(bev, cameras), "bev": bev, **view_out}
        if self.perspective is not None and self.training:
            out["persp_logits"], out["persp_depth"] = self.perspective(feats)
        if self.bev_aux is not None and self.training:
            out["bev_logits"], out["bev_codes"] = self.bev_aux(bev)
        if self.depth_aux is not None and self.training:
            out["depth_probs"] = self.depth_aux(feats)
        return out

    def encode_bev(self, K, cam2ego, images=None, features=None, image_hw=None) -> torch.Tensor:
        """BEV features (B, bev_h * bev_w, D) alone (what ``bsg extract-bev`` stores)."""
        feats, image_hw = self.camera_features(images, features, image_hw)
        return self.view_transform(feats, K, cam2ego, image_hw)[0]

    def view_transform(self, feats, K, cam2ego, image_hw) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """BEV features (B, bev_h * bev_w, D) and the view transformer's own outputs (LSS: ``depth_probs``;
        BEVFormer: none)."""
        enc = self.encoder(feats, K.float(), cam2ego.float(), image_hw)
        if isinstance(enc, dict):
            return enc["bev"], {k: v for k, v in enc.items() if k != "bev"}
        return enc, {}

    def camera_features(self, images, features, image_hw):
        """(B, N, D, Hf, Wf) features of every camera, computed in one backbone call over B * N images."""
        if (images is None) == (features is None):
            raise ValueError("BEVDetector: give exactly one of images or features")
        if images is not None:
            B, N, C, H, W = images.shape
            x = (images.reshape(B * N, C, H, W).float() - self.pixel_mean) / self.pixel_std  # (B*N, 3, H, W)
            image_hw = (H, W)
        else:
            if image_hw is None:
                raise ValueError("BEVDetector: precomputed features need image_hw, the size K refers to")
            B, N, C, H, W = features.shape
            x = features.reshape(B * N, C, H, W).float()  # (B*N, C, Hf, Wf)
        f = self.backbone(x)
        return f.view(B, N, *f.shape[1:]), tuple(image_hw)  # (B, N, D, Hf, Wf)


def build_encoder(cfg) -> BEVEncoder | LSSEncoder:
    """The view transformer named by ``cfg.model.view_transformer``."""
    m = cfg.model
    if m.view_transformer in ("lss", "bevdepth"):
        cls = BEVDepthEncoder if m.view_transformer == "bevdepth" else LSSEncoder
        return cls(
            dim=m.embed_dim,
            bev_h=m.bev_h,
            bev_w=m.bev_w,
            x_range=m.x_range,
            y_range=m.y_range,
            z_range=m.z_range,
            depth_range=m.depth_range,
            depth_step=m.depth_step,
        )
    return BEVEncoder(
        dim=m.embed_dim,
        bev_h=m.bev_h,
        bev_w=m.bev_w,
        x_range=m.x_range,
        y_range=m.y_range,
        num_z=m.num_z,
        z_range=m.z_range,
        num_offsets=m.num_offsets,
        num_layers=m.encoder_layers,
        num_heads=m.num_heads,
        ffn_dim=m.ffn_dim,
        dropout=m.dropout,
        depth_eps=m.depth_eps,
    )


def build_model(cfg) -> BEVDetector:
    m = cfg.model
    encoder = build_encoder(cfg)
    head = DetectionHead(
        dim=m.embed_dim,
        num_queries=m.num_queries,
        num_layers=m.decoder_layers,
        num_heads=m.num_heads,
        ffn_dim=m.ffn_dim,
        dropout=m.dropout,
        num_classes=m.num_classes,
        x_range=m.x_range,
        y_range=m.y_range,
        box_z_range=m.box_z_range,
        cell_centres=encoder.cell_centres,
        axis_aligned=m.box_mode == "aabb",
        grid_z=m.grid_query_z if m.query_init == "grid" else None,
        bev_content=m.query_content == "bev",
        attention=m.decoder_attention,
        num_points=m.decoder_points,
        bev_hw=(m.bev_h, m.bev_w),
        image_attention=m.decoder_image_attention,
        depth_eps=m.depth_eps,
    )
    perspective = PerspectiveHead(m.embed_dim, m.num_classes) if m.perspective_aux else None
    bev_aux = BevAuxHead(m.embed_dim, m.num_classes) if m.bev_aux else None
    backbone = build_backbone(cfg)
    # built last, so that switching it on leaves the initial weights of every other part unchanged
    depth_aux = DepthAuxHead(m.embed_dim, m.depth_range, m.depth_step) if m.dense_depth_aux else None
    return BEVDetector(backbone, encoder, head, perspective, bev_aux, depth_aux)
