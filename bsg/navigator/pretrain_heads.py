"""The pretraining heads of the BSG navigator and the tap that gives them the navigator's hidden states.

:class:`EncoderTap` records the outputs of the navigator's cross-modal encoders during one
:meth:`~bsg.navigator.model.Navigator.step` (forward hooks: the navigator's code and state-dict keys stay as
finetuning uses them); :class:`PretrainHeads` holds what only pretraining trains (``bsg train-nav --init`` drops it):
the MLM readouts and transform (the decoder is the navigator's word embedding, BERT's tying), the MRC classifier and
the progress monitor. Shapes: R samples, L words, T tokens of an encoder, D hidden size, C classes.
"""

from __future__ import annotations

import torch
from torch import nn

from bsg.navigator.model import Navigator, ffn_head
from bsg.navigator.pretrain_targets import NUM_CLASSES


class EncoderTap:
    """Records, during one :meth:`Navigator.step`, the output (B, T, D) and token mask (B, T) of each cross-modal
    encoder the navigator has: ``local`` (panoramic: stop, candidates, views, objects), ``pano_global`` (stop,
    nodes), ``graph`` (BSG: stop, nodes), ``grid`` (BSG: stop, cells, objects)."""

    def __init__(self, model: Navigator):
        self.modules = {}
        if model.use_pano:
            self.modules.update(local=model.local, pano_global=model.pano_global.encoder)
        if model.use_bsg:
            self.modules.update(graph=model.graph.encoder, grid=model.grid)
        self.out: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}
        self._handles: list = []

    def __enter__(self) -> EncoderTap:
        self.out = {}
        for name, module in self.modules.items():

            def hook(_module, args, kwargs, output, name=name):
                mask = args[1] if len(args) > 1 else kwargs["mask"]
                self.out[name] = (output, mask)

            self._handles.append(module.register_forward_hook(hook, with_kwargs=True))
        return self

    def __exit__(self, *exc) -> None:
        for h in self._handles:
            h.remove()
        self._handles = []


class TextReadout(nn.Module):
    """The language side of an LXMERT cross-modal layer: (B, L, D) words attend to (B, T, D) map tokens, then a
    feed-forward block; (B, L, D)."""

    def __init__(self, d: int, heads: int, ffn: int, dropout: float):
        super().__init__()
        self.cross = nn.MultiheadAttention(d, heads, dropout=dropout, batch_first=True)
        self.ffn = nn.Sequential(nn.Linear(d, ffn), nn.GELU(), nn.Dropout(dropout), nn.Linear(ffn, d))
        self.norms = nn.ModuleList(nn.LayerNorm(d) for _ in range(2))

    def forward(self, words, tokens, token_mask):
        h, _ = self.cross(words, tokens, tokens, key_padding_mask=~token_mask, need_weights=False)
        x = self.norms[0](words + h)
        return self.norms[1](x + self.ffn(x))


class PretrainHeads(nn.Module):
    """MLM (a readout per branch + transform; the decoder is the navigator's word embedding), MRC (panoramic
    views -> class distribution) and the progress monitor (two stop tokens -> progress logit)."""

    def __init__(self, model: Navigator, vocab_size: int, num_classes: int = NUM_CLASSES):
        super().__init__()
        m = model.cfg.model
        d = m.hidden
        branches = [b for b, on in (("pano", model.use_pano), ("bsg", model.use_bsg)) if on]
        self.readout = nn.ModuleDict({b: TextReadout(d, m.num_heads, m.ffn_dim, m.dropout) for b in branches})
        self.mlm_transform = nn.Sequential(nn.Linear(d, d), nn.GELU(), nn.LayerNorm(d))
        self.mlm_bias = nn.Parameter(torch.zeros(vocab_size))
        if model.use_pano:
            self.mrc = ffn_head(d, num_classes)
        self.pm = nn.Sequential(nn.Linear(2 * d, d), nn.ReLU(), nn.LayerNorm(d), nn.Linear(d, 1))


def branch_tokens(tap: EncoderTap, branch: str) -> tuple[torch.Tensor, torch.Tensor]:
    """(R, T, D) tokens and (R, T) mask of a branch's two encoders: panoramic local + global, BSG graph + grid."""
    names = ("local", "pano_global") if branch == "pano" else ("graph", "grid")
    return torch.cat([tap.out[n][0] for n in names], 1), torch.cat([tap.out[n][1] for n in names], 1)
