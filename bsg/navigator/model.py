"""The BSG navigator: a text encoder, the panoramic basic agent (DUET) and the BEV Scene Graph branch (the paper).

Shapes: B episodes, L tokens, V panoramic views, K candidates, N map nodes (+1: index 0 of every map-space score
is the stop action), Q BEV cells, M objects, D hidden size. All scores are logits; masks are True for real entries.

- Text (sec. 3.2): WordPiece embeddings + positions, ``text_layers`` transformer layers.
- Panoramic branch (DUET): local encoder over [stop, candidates, views] (a candidate token is the feature of the
  view nearest its direction plus its own direction), global encoder over [stop, map nodes] with position features
  and a learned graph-distance bias in self-attention; dynamic fusion ``w = sigmoid(Linear([g_stop, l_stop]))``,
  ``s = w s_global + backtrack((1 - w) s_local)``.
- BSG branch (paper): the current BEV B_t (projected to D, + a learned embedding per cell) updated by
  cross-attention to B_{t-1} over the overlap Omega^o (Eq. 2); node embeddings = mean of the |Omega^n| nearest cells
  (Eq. 3, averaged over observations); graph-level encoder over [stop, nodes] -> s^g (Eq. 4-5); grid-level encoder
  over [stop, cells (, objects)] -> s^l (Eq. 6-7) pooled to candidates by Gaussian weights (Eq. 7-8), backtracked
  to the map (Eq. 9) and fused ``s = W_f s_hat^c + (1 - W_f) s^g`` (Eq. 10).
- The branches combine as ``bsg_weight * s_bsg + (1 - bsg_weight) * s_pano``.
- ``policy.fusion=learned`` (not in the paper): W_f and the branch weight become, per step, sigmoid(Linear) of the
  two fused encoders' stop tokens ([graph, grid] and [BSG graph, panoramic global]), DUET's dynamic fusion; the
  linear layers start at zero weights and bias logit(constant), so an untrained model fuses as ``fixed`` does.
- REVERIE: object tokens (feature + direction) join the panoramic local encoder and the grid-level encoder; each
  gives object scores and the two are averaged.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from bsg.navigator.bsg_ops import backtrack
from bsg.navigator.config import NavConfig
from m3d2.annotations import load_classes

NEG = -1e4  # logit of a masked entry (finite: weighted sums of masked logits stay finite)


def ffn_head(d: int, out: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d, d), nn.ReLU(), nn.LayerNorm(d), nn.Linear(d, out))


def _constant_gate(d_in: int, value: float) -> nn.Linear:
    """A Linear(d_in, 1) whose sigmoid is ``value`` for every input until it trains (zero weights, logit bias)."""
    gate = nn.Linear(d_in, 1)
    nn.init.zeros_(gate.weight)
    nn.init.constant_(gate.bias, math.log(value / (1 - value)))
    return gate


class TextMemory:
    """A rollout's encoded instructions ``text`` (B, L, D) and ``mask`` (B, L), with the keys and values of every
    cross-attention layer of the model projected from them once (the text does not change between steps):
    :meth:`rows` selects the episodes of a step. Passed to :meth:`Navigator.step` in place of the text."""

    def __init__(self, text: torch.Tensor, mask: torch.Tensor, kv: dict):
        self.text, self.mask, self.kv = text, mask, kv

    def rows(self, idx) -> TextMemory:
        return TextMemory(self.text[idx], self.mask[idx], {k: (a[idx], b[idx]) for k, (a, b) in self.kv.items()})


def _heads(x: torch.Tensor, heads: int) -> torch.Tensor:
    """(B, L, D) -> (B, heads, L, D / heads)."""
    return x.unflatten(-1, (heads, -1)).transpose(1, 2)


class CrossModalLayer(nn.Module):
    """LXMERT-style: cross-attention to the text, self-attention (with an optional additive bias), feed-forward."""

    def __init__(self, d: int, heads: int, ffn: int, dropout: float):
        super().__init__()
        self.cross = nn.MultiheadAttention(d, heads, dropout=dropout, batch_first=True)
        self.self_attn = nn.MultiheadAttention(d, heads, dropout=dropout, batch_first=True)
        self.ffn = nn.Sequential(nn.Linear(d, ffn), nn.GELU(), nn.Dropout(dropout), nn.Linear(ffn, d))
        self.norms = nn.ModuleList(nn.LayerNorm(d) for _ in range(3))
        self.drop = nn.Dropout(dropout)
        self.heads = heads

    def text_kv(self, text: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The cross-attention's keys and values of (B, L, D) ``text``, split into heads: (B, H, L, D / H) each."""
        d = text.shape[-1]
        w, b = self.cross.in_proj_weight, self.cross.in_proj_bias
        return (_heads(F.linear(text, w[d : 2 * d], b[d : 2 * d]), self.heads),
                _heads(F.linear(text, w[2 * d :], b[2 * d :]), self.heads))

    def forward(self, x, attn, text, kv=None):
        """``attn``: the self-attention's additive mask (B * heads, L, L) (:meth:`CrossModalEncoder.self_mask`);
        ``text``: a :class:`TextMemory` (the keys and values of this layer in ``kv``, else projected here)."""
        k, v = kv if kv is not None else self.text_kv(text.text)
        d = x.shape[-1]
        q = _heads(F.linear(x, self.cross.in_proj_weight[:d], self.cross.in_proj_bias[:d]), self.heads)
        p = self.cross.dropout if self.training else 0.0
        h = F.scaled_dot_product_attention(q, k, v, attn_mask=text.mask[:, None, None, :], dropout_p=p)
        x = self.norms[0](x + self.drop(self.cross.out_proj(h.transpose(1, 2).flatten(2))))
        h, _ = self.self_attn(x, x, x, attn_mask=attn, need_weights=False)
        x = self.norms[1](x + self.drop(h))
        return self.norms[2](x + self.drop(self.ffn(x)))


class CrossModalEncoder(nn.Module):
    def __init__(self, layers: int, d: int, heads: int, ffn: int, dropout: float):
        super().__init__()
        self.layers = nn.ModuleList(CrossModalLayer(d, heads, ffn, dropout) for _ in range(layers))
        self.heads = heads

    def self_mask(self, mask, bias=None) -> torch.Tensor:
        """The self-attention's additive mask of every layer: (B * heads, L, L), NEG at padded keys, + ``bias``."""
        attn = torch.where(mask[:, None, :], 0.0, NEG).to(bias.dtype if bias is not None else torch.float32)
        attn = attn.expand(-1, mask.shape[1], -1)
        if bias is not None:
            attn = attn + bias
        return attn.repeat_interleave(self.heads, dim=0)

    def forward(self, x, mask, text: TextMemory, bias=None):
        attn = self.self_mask(mask, bias).to(x.dtype)
        for layer in self.layers:
            x = layer(x, attn, text, text.kv.get(id(layer)))
        return x


class TextEncoder(nn.Module):
    def __init__(self, vocab: int, d: int, heads: int, ffn: int, layers: int, max_len: int, dropout: float):
        super().__init__()
        self.tok = nn.Embedding(vocab, d)
        self.pos = nn.Embedding(max_len, d)
        self.norm = nn.LayerNorm(d)
        layer = nn.TransformerEncoderLayer(d, heads, ffn, dropout, batch_first=True, activation="gelu")
        self.encoder = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False) if layers else None

    def forward(self, ids, mask):
        pos = torch.arange(ids.shape[1], device=ids.device)
        x = self.norm(self.tok(ids) + self.pos(pos)[None])
        return self.encoder(x, src_key_padding_mask=~mask) if self.encoder is not None else x


class GraphEncoder(nn.Module):
    """[stop, map nodes] with position features and a learned graph-distance bias (DUET's global encoder)."""

    def __init__(self, cfg: NavConfig, layers: int):
        m = cfg.model
        super().__init__()
        self.stop = nn.Parameter(torch.zeros(m.hidden))
        self.pos = nn.Sequential(nn.Linear(7, m.hidden), nn.LayerNorm(m.hidden))
        self.visited = nn.Embedding(2, m.hidden)
        self.dist_bias = nn.Linear(1, 1)
        self.encoder = CrossModalEncoder(layers, m.hidden, m.num_heads, m.ffn_dim, m.dropout)
        self.head = ffn_head(m.hidden)

    def forward(self, nodes, node_pos, visited, mask, pair_dist, text: TextMemory, stop_extra=None):
        b = nodes.shape[0]
        x = nodes + self.pos(node_pos) + self.visited(visited.long())
        stop = self.stop.expand(b, 1, -1) if stop_extra is None else self.stop + stop_extra[:, None]
        x = torch.cat([stop, x], dim=1)
        m = torch.cat([mask.new_ones(b, 1), mask], dim=1)
        bias = self.dist_bias(pair_dist[..., None]).squeeze(-1)
        out = self.encoder(x, m, text, bias)
        return self.head(out).squeeze(-1), out[:, 0]


class Navigator(nn.Module):
    """See the module docstring; :meth:`step` scores one step of a batch (inputs built by ``bsg.navigator.agent``)."""

    def __init__(self, cfg: NavConfig, vocab_size: int, bev_dim: int, pano_dim: int, obj_dim: int = 0,
                 num_cells: int = 121):
        super().__init__()
        m, p = cfg.model, cfg.policy
        d = m.hidden
        self.cfg = cfg
        self.use_pano, self.use_bsg = p.branch in ("full", "pano"), p.branch in ("full", "bsg")
        self.text = TextEncoder(vocab_size, d, m.num_heads, m.ffn_dim, m.text_layers, m.max_text_len, m.dropout)
        self.angle = nn.Sequential(nn.Linear(m.angle_dim, d), nn.LayerNorm(d))
        if p.progress_feature:
            self.progress = nn.Linear(1, d)
        if obj_dim:
            self.obj_proj = nn.Sequential(nn.Linear(obj_dim, d), nn.LayerNorm(d))
            if m.object_classes:
                # rows: the class_ids of annotations/classes.csv, then one for "none of them" (s["obj_classes"] in
                # [0, len(classes)]; the agent maps the store's -1 to the last row)
                self.obj_class = nn.Embedding(len(load_classes()) + 1, d)
        if self.use_pano:
            self.view_proj = nn.Sequential(nn.Linear(pano_dim, d), nn.LayerNorm(d))
            self.token_type = nn.Embedding(4, d)  # 0 stop, 1 candidate, 2 other view, 3 object
            self.local_stop = nn.Parameter(torch.zeros(d))
            self.local = CrossModalEncoder(m.pano_layers, d, m.num_heads, m.ffn_dim, m.dropout)
            self.local_head = ffn_head(d)
            self.pano_global = GraphEncoder(cfg, m.pano_layers)
            self.fuse = nn.Linear(2 * d, 1)
            if obj_dim:
                self.pano_obj_head = ffn_head(d)
        if self.use_bsg:
            self.bev_proj = nn.Sequential(nn.Linear(bev_dim, d), nn.LayerNorm(d))
            self.cell_embed = nn.Parameter(torch.zeros(num_cells, d))
            self.update = nn.MultiheadAttention(d, m.num_heads, dropout=m.dropout, batch_first=True)
            self.update_norm = nn.LayerNorm(d)
            self.graph = GraphEncoder(cfg, m.bsg_layers)
            self.grid_stop = nn.Parameter(torch.zeros(d))
            self.grid = CrossModalEncoder(m.bsg_layers, d, m.num_heads, m.ffn_dim, m.dropout)
            self.grid_head = ffn_head(d)
            if obj_dim:
                self.grid_obj_type = nn.Parameter(torch.zeros(d))
                self.grid_obj_head = ffn_head(d)
        nn.init.normal_(self.text.tok.weight, std=0.02)
        with torch.no_grad():  # N(0, 1) scaled in place: no random draw, so 1.0 leaves every parameter as it was
            self.text.pos.weight.mul_(m.pos_init_std)
        if p.fusion == "learned":  # created last: the fixed fusion's parameters and RNG draws stay as they were
            if self.use_bsg and p.decision == "both":
                self.fuse_grid = _constant_gate(2 * d, p.fuse_weight)
            if self.use_pano and self.use_bsg:
                self.fuse_branch = _constant_gate(2 * d, p.bsg_weight)

    # -- per-observation encoders -----------------------------------------------------------------------------------
    def encode_text(self, ids, mask):
        return self.text(ids, mask)

    def text_memory(self, text: torch.Tensor, mask: torch.Tensor) -> TextMemory:
        """The :class:`TextMemory` of encoded ``text``: every cross-attention layer's keys and values, once."""
        kv = {id(m): m.text_kv(text) for m in self.modules() if isinstance(m, CrossModalLayer)}
        return TextMemory(text, mask, kv)

    def encode_views(self, feats, angles):
        """(B, V, Dp) view features and (B, V, 4) angle features (relative to the agent) -> (B, V, D)."""
        return self.view_proj(feats) + self.angle(angles)

    def encode_bev(self, bev, prev=None, overlap=None):
        """Eq. 2: (B, Q, Db) BEV -> (B, Q, D); with ``prev`` (B, Q, D) the previous step's updated BEV and
        ``overlap`` (B, Q, Q) bool (new cell j may attend to old cell i), cells with no allowed key keep their value."""
        x = self.bev_proj(bev) + self.cell_embed[None]
        if prev is None or not self.cfg.policy.bev_update:
            return x
        allowed = overlap.any(dim=-1)  # (B, Q) new cells inside the overlap
        mask = torch.where(overlap, 0.0, NEG).to(x.dtype)
        mask = mask.repeat_interleave(self.cfg.model.num_heads, dim=0)
        h, _ = self.update(x, prev, prev, attn_mask=mask, need_weights=False)
        return torch.where(allowed[..., None], self.update_norm(x + h), x)

    # -- one step -----------------------------------------------------------------------------------------------------
    def step(self, text: TextMemory, s: dict) -> dict:
        """Scores of one step. ``text``: the instructions of the step's episodes (:meth:`text_memory`, or a
        :class:`TextMemory` without keys and values: the layers then project them). ``s`` holds the step's tensors
        (see ``bsg.navigator.agent.StepInputs``); returns
        ``logits`` (B, 1 + N) in map space (stop first; visited and padded nodes masked), ``pano`` / ``bsg`` (the
        branches' own map-space logits, when present) and ``objects`` (B, M) when objects are given."""
        out = {}
        node_mask, visited = s["node_mask"], s["node_visited"]
        valid = torch.cat([node_mask.new_ones(node_mask.shape[0], 1), node_mask & ~visited], dim=1)
        n = node_mask.shape[1]
        has_obj = "obj_feats" in s
        obj_scores = []
        extra = self.progress(s["progress"]) if hasattr(self, "progress") else None  # (B, D) or None
        stop_add = 0.0 if extra is None else extra[:, None]
        if has_obj:
            objs = self.obj_proj(s["obj_feats"]) + self.angle(s["obj_angles"])
            if hasattr(self, "obj_class"):
                objs = objs + self.obj_class(s["obj_classes"])
        if self.use_pano:
            b, k = s["cand_mask"].shape
            views = s["views"]  # (B, V, D) already encoded
            cand = torch.gather(views, 1, s["cand_view"][..., None].expand(-1, -1, views.shape[-1]))
            cand = cand + self.angle(s["cand_angles"]) + self.token_type.weight[1]
            parts = [self.local_stop.expand(b, 1, -1) + self.token_type.weight[0] + stop_add, cand,
                     views + self.token_type.weight[2]]
            masks = [s["cand_mask"].new_ones(b, 1), s["cand_mask"], s["view_mask"]]
            if has_obj:
                parts.append(objs + self.token_type.weight[3])
                masks.append(s["obj_mask"])
            x = self.local(torch.cat(parts, 1), torch.cat(masks, 1), text)
            local = self.local_head(x[:, : 1 + k]).squeeze(-1)
            local = local.masked_fill(~torch.cat([masks[0], s["cand_mask"]], 1), 0.0)
            glob, g_stop = self.pano_global(s["pano_nodes"], s["node_pos"], visited, node_mask, s["pair_dist"],
                                            text, extra)
            w = torch.sigmoid(self.fuse(torch.cat([g_stop, x[:, 0]], dim=-1)))  # (B, 1)
            pano = w * glob + backtrack((1 - w) * local, s["cand_node"], s["cand_mask"], s["cand_visited"], n)
            out["pano"] = pano.masked_fill(~valid, NEG)
            if has_obj:
                obj_scores.append(self.pano_obj_head(x[:, x.shape[1] - objs.shape[1]:]).squeeze(-1))
        if self.use_bsg:
            p = self.cfg.policy
            b, q = s["bev"].shape[:2]
            graph, graph_stop = self.graph(s["bsg_nodes"], s["node_pos"], visited, node_mask, s["pair_dist"], text,
                                           extra)
            parts = [self.grid_stop.expand(b, 1, -1) + stop_add, s["bev"]]
            masks = [node_mask.new_ones(b, 1 + q)]
            if has_obj:
                parts.append(objs + self.grid_obj_type)
                masks.append(s["obj_mask"])
            x = self.grid(torch.cat(parts, 1), torch.cat(masks, 1), text)
            cells = self.grid_head(x[:, : 1 + q]).squeeze(-1)  # (B, 1 + Q): stop, s^l
            out["grid"] = cells[:, 1:]
            pooled = (cells[:, 1:][torch.arange(b)[:, None, None], s["pool_idx"]] * s["pool_w"]).sum(-1)  # (B, K)
            local = torch.cat([cells[:, :1], pooled], dim=1).masked_fill(
                ~torch.cat([s["cand_mask"].new_ones(b, 1), s["cand_mask"]], 1), 0.0)
            grid = backtrack(local, s["cand_node"], s["cand_mask"], s["cand_visited"], n)
            if p.decision == "graph":
                bsg = graph
            elif p.decision == "grid":
                bsg = grid
            else:
                wf = (torch.sigmoid(self.fuse_grid(torch.cat([graph_stop, x[:, 0]], dim=-1)))
                      if hasattr(self, "fuse_grid") else p.fuse_weight)  # (B, 1) or the constant
                bsg = wf * grid + (1 - wf) * graph
            out["bsg"] = bsg.masked_fill(~valid, NEG)
            if has_obj:
                obj_scores.append(self.grid_obj_head(x[:, 1 + q:]).squeeze(-1))
        if self.use_pano and self.use_bsg:
            wb = (torch.sigmoid(self.fuse_branch(torch.cat([graph_stop, g_stop], dim=-1)))
                  if hasattr(self, "fuse_branch") else self.cfg.policy.bsg_weight)
            logits = wb * out["bsg"] + (1 - wb) * out["pano"]
        else:
            logits = out["pano"] if self.use_pano else out["bsg"]
        out["logits"] = logits.masked_fill(~valid, NEG)
        if has_obj:
            out["objects"] = torch.stack(obj_scores).mean(0).masked_fill(~s["obj_mask"], NEG)
        return out
