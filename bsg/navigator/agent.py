"""Rollouts of the navigator through :class:`~bsg.nav.env.NavEnv`: teacher forcing, student forcing, inference.

Each step, for the episodes still running: the map takes the current viewpoint (visited) and its candidates; the
stores give the panorama's views, the BEV and the objects of the viewpoint; the model scores the map's nodes
(stop first); the action is the demonstrator's (teacher forcing), a sample of the policy (student forcing, supervised
by the demonstrator: DAgger's pseudo-interactive demonstrator as DUET uses it) or the best node (inference). A chosen
map node that is not a neighbour is reached by the environment's global move along known edges.

The demonstrator (R2R, REVERIE) picks the unvisited map node minimising d(here, node) + d(node, goal) over the scan's
graph, or stop at the goal; for R4R it follows the reference path (the next reference viewpoint after the furthest
one reached, through the map node nearest to it), since the goal alone loses path fidelity.
At the step limit an inference rollout goes back to the visited node with the highest stop probability (DUET).

A step's inputs are assembled for the whole batch at once: what depends only on the viewpoint (its BEV
neighbourhoods and Gaussian pooling weights) or on the viewpoint and the agent's heading (the views' angle
features, the view nearest each candidate) is computed once and cached by the agent; node features are a few
gathers and means over the batch's observations (:func:`~bsg.navigator.topomap.node_features`), map distances one
shortest-path call (:func:`~bsg.navigator.topomap.batch_distances`), the rest array operations over the batch.
The values are those of the per-episode computation they replace (``tests/nav_reference.py`` keeps it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from bsg.nav.data import Episode
from bsg.nav.env import NavEnv
from bsg.nav.graph import heading_elevation, wrap_angle
from bsg.navigator.bsg_ops import grid_extent, nearest_cells, overlap_masks, pooling_weights
from bsg.navigator.topomap import FeatureBank, TopoMap, batch_distances, node_features

DIST_SCALE = 10.0  # metres -> position features of order 1
CACHE_LIMIT = 50_000  # entries of each per-viewpoint cache (emptied when full: values are recomputed identically)


@dataclass
class Stores:
    """What the navigator reads per viewpoint: ``bev`` (``get`` -> (Q, D), ``cell_centres`` (Q, 2)), ``pano``
    (``get`` -> (V, D), ``angles`` -> (V, 2) world heading / elevation), ``objects`` (``get`` -> (M, D),
    ``objects`` -> (ids, angles, classes)); any may be None when the branch or the dataset does not use it."""

    bev: object = None
    pano: object = None
    objects: object = None


def angle_features(heading, elevation) -> np.ndarray:
    h, e = np.asarray(heading, dtype=np.float64), np.asarray(elevation, dtype=np.float64)
    return np.stack([np.sin(h), np.cos(h), np.sin(e), np.cos(e)], axis=-1).astype(np.float32)


def nearest_direction(angles: np.ndarray, heading: np.ndarray, elevation: np.ndarray) -> np.ndarray:
    """(K,) index of the (V, 2) view direction nearest each (heading, elevation) direction (angle between them)."""

    def unit(h, e):
        return np.stack([np.sin(h) * np.cos(e), np.cos(h) * np.cos(e), np.sin(e)], axis=-1)

    v = unit(angles[:, 0], angles[:, 1])
    c = unit(np.asarray(heading), np.asarray(elevation))
    return np.argmax(c @ v.T, axis=1) if len(c) else np.zeros(0, dtype=np.int64)


def demonstrator_target(ep: Episode, graph, tmap: TopoMap, here: int, r4r: bool, teacher: str = "nearest") -> int:
    """Map-space target (0 = stop, else 1 + node index) of the pseudo-interactive demonstrator: R2R / REVERIE head
    for the goal; R4R for a node of the reference path, chosen by ``teacher`` (``policy.path_teacher``):
    ``nearest`` the node after the last visit of the current one, off the path the reference node nearest to here
    (the R4R paths' loops are skipped: a shortcut to the goal); ``ordered`` the first reference node, in path order,
    not visited yet, and stop once every one is (the reference walked in its order, loops included)."""
    cur = graph.index[tmap.ids[here]]
    if r4r:
        ref = graph.indices(ep.path)
        goal = _ordered_goal(ref, graph, tmap) if teacher == "ordered" else _nearest_goal(ref, graph, cur)
        if goal is None:
            return 0
    else:
        goal = graph.index[ep.goal]
        if cur == goal:
            return 0
    g = tmap.graph_indices(graph)
    d = np.where(np.asarray(tmap.visited), np.inf, graph.dist[cur, g] + graph.dist[g, goal])
    j = int(np.argmin(d))  # the first unvisited node of the smallest finite detour, else stop
    return j + 1 if d[j] < np.inf else 0


def _nearest_goal(ref: list[int], graph, cur: int) -> int | None:
    """``nearest``: the reference node after the last visit of ``cur``, off the path the nearest (None: stop)."""
    reached = [k for k, r in enumerate(ref) if r == cur]
    if reached and reached[-1] == len(ref) - 1:
        return None
    if reached:
        return ref[reached[-1] + 1]
    return ref[int(np.argmin(graph.dist[cur, ref]))]  # off the path: head for the reference viewpoint nearest here


def _ordered_goal(ref: list[int], graph, tmap: TopoMap) -> int | None:
    """``ordered``: the first reference node, in path order, not visited yet (None: every one is, stop)."""
    seen = {int(n) for n, v in zip(tmap.graph_indices(graph), tmap.visited) if v}
    return next((r for r in ref if r not in seen), None)


@dataclass
class _Step:
    """One step's active episodes and their candidates, shared by the parts of the input assembly: ``act`` the
    active rows as an array, ``tmaps`` their maps, ``here`` each one's current node, ``keys`` its (scan,
    viewpoint), ``ks`` its candidate count, ``K`` the largest; (A, K) candidate arrays (``cand_node``: 1 + node
    index, 0 padded)."""

    active: list[int]
    act: np.ndarray
    tmaps: list
    here: list[int]
    keys: list[tuple[str, str]]
    ks: np.ndarray
    K: int
    cand_mask: np.ndarray
    cand_node: np.ndarray
    cand_visited: np.ndarray
    cand_angles: np.ndarray

    @property
    def unvisited(self) -> np.ndarray:
        return self.cand_mask & ~self.cand_visited


class Agent:
    """Runs ``model`` on batches of episodes; see the module docstring."""

    def __init__(self, model, cfg, env: NavEnv, tokenizer, stores: Stores, device, r4r: bool = False, budget: int = 15):
        self.model, self.cfg, self.env, self.tok, self.stores = model, cfg, env, tokenizer, stores
        self.device, self.r4r, self.budget = torch.device(device), r4r, budget
        # a dict: every step of every episode of a batch is recorded, trace[b] the steps of episode b (show-nav,
        # navigate --record); None: nothing is kept
        self.trace: dict[int, list[dict]] | None = None
        if model.use_bsg:
            self.cells = np.asarray(stores.bev.cell_centres, dtype=np.float64)
            self.extent = grid_extent(self.cells)
        # per (scan, viewpoint): BEV neighbourhoods and pooling weights of the node and its candidates; per (scan,
        # viewpoint, heading, elevation): the views' angle features and the view nearest each candidate
        self._geometry: dict[tuple[str, str], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._directions: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def _t(self, x, dtype=torch.float32):
        return torch.as_tensor(np.asarray(x), dtype=dtype, device=self.device)

    def rollout(self, episodes: list[Episode], mode: str, autocast=None) -> dict:
        """``mode``: teacher | sample | argmax. Returns ``loss`` (sum over steps of the cross-entropy with the
        demonstrator, / batch; 0 for argmax), ``branch_loss``, ``og_loss``, ``steps``, the submission ``entries``,
        ``pred_objects``."""
        return self.rollouts(episodes, (mode,), autocast)[0]

    def rollouts(self, episodes: list[Episode], modes: tuple[str, ...], autocast=None) -> list[dict]:
        """One rollout of ``episodes`` per mode, run as one batch of ``len(modes) x len(episodes)`` (the model sees
        bigger matrices, the input assembly runs once per step for all): the list of what :meth:`rollout` returns
        for each mode, in order. Each mode's episodes are scored, sampled and supervised as in a rollout of their
        own; only the float rounding of the batched matrix products differs."""
        n = len(episodes)
        every = [ep for _ in modes for ep in episodes]
        group = np.repeat(np.arange(len(modes)), n)  # row -> its mode
        model, p, dev = self.model, self.cfg.policy, self.device
        train = [m != "argmax" for m in modes]
        env = self.env
        obs = env.reset(every)
        B = len(every)
        # the instructions encoded once for every mode, each cross-attention layer's keys and values projected once
        ids, mask = self.tok.encode([ep.instruction for ep in episodes], self.cfg.model.max_text_len)
        ctx = autocast() if autocast is not None else torch.autocast(dev.type, enabled=False)
        with ctx:
            text_mask = self._t(mask, torch.bool)
            memory = model.text_memory(model.encode_text(self._t(ids, torch.long), text_mask), text_mask)
        maps = [TopoMap() for _ in range(B)]
        banks = {"pano": FeatureBank(), "bsg": FeatureBank()}  # the batch's observed node features
        prev_bev: list = [None] * B
        prev_pos: list = [None] * B
        obj_pred: list[dict[int, int]] = [{} for _ in range(B)]
        zero = torch.zeros((), device=dev)
        nav_loss, og_loss, branch_loss = [zero] * len(modes), [zero] * len(modes), [zero] * len(modes)
        n_steps = [0] * len(modes)
        for t in range(self.budget + 2):
            active = [b for b in range(B) if not obs.done[b]]
            if not active:
                break
            if t >= self.budget:  # the step limit: return to the best stop node (inference), else stop
                actions: list = [None] * B
                for b in active:
                    if not train[group[b]] and p.return_to_best and t == self.budget:
                        here = maps[b].index[obs.viewpoints[b]]
                        best = max(maps[b].stop_scores, key=maps[b].stop_scores.get)
                        if best != maps[b].ids[here]:
                            actions[b] = best
                obs = env.step(actions)
                continue
            s, info = self._inputs(obs, active, maps, banks, prev_bev, prev_pos, t, autocast)
            ctx = autocast() if autocast is not None else torch.autocast(dev.type, enabled=False)
            if t == 0 and len(modes) > 1:  # every mode starts from the same inputs: its first step scored once
                with ctx:
                    out = model.step(memory, {k: v[:n] for k, v in s.items()})
                out = {k: v.repeat(len(modes), *([1] * (v.dim() - 1))) for k, v in out.items()}
            else:
                with ctx:
                    out = model.step(memory.rows(torch.as_tensor(np.asarray(active) % n, device=dev)), s)
            logits = out["logits"].float()
            rows = group[active]  # (A,) the mode of each active row
            targets = [
                demonstrator_target(every[b], env.world.graph(every[b].scan), maps[b], info["here"][i], self.r4r,
                                    self.cfg.policy.path_teacher)
                if train[rows[i]] else 0
                for i, b in enumerate(active)
            ]
            for g in range(len(modes)):
                n_steps[g] += int((rows == g).sum())
            if any(train[g] for g in rows):
                self._add_losses(out, logits, targets, info, rows, train, nav_loss, branch_loss, og_loss)
            probs = torch.softmax(logits.detach(), dim=-1)
            if self.trace is not None:
                self._record(out, s, active, maps, obs, probs)
            choice = self._choose(probs, targets, rows, modes, [len(maps[b]) for b in active])
            actions = [None] * B
            stop = probs[:, 0].tolist()
            for i, b in enumerate(active):
                tmap = maps[b]
                here = info["here"][i]
                tmap.stop_scores[tmap.ids[here]] = stop[i]
                if "objects" in out and info["obj_ids"][i]:
                    obj_pred[b][here] = info["obj_ids"][i][int(out["objects"][i, : len(info["obj_ids"][i])].argmax())]
                c = int(choice[i])
                actions[b] = None if c == 0 else tmap.ids[c - 1]
            obs = env.step(actions)
        pred = []
        trajectories = env.trajectories()
        for b in range(B):
            final = maps[b].index.get(trajectories[b][-1][0])
            pred.append(obj_pred[b].get(final) if final is not None else None)
        entries = env.submission(pred if self.stores.objects is not None else None)
        scale = 1.0 / n
        return [
            {
                "loss": nav_loss[g] * scale,
                "branch_loss": branch_loss[g] * scale,
                "og_loss": og_loss[g] * scale,
                "steps": n_steps[g],
                "entries": entries[g * n : (g + 1) * n],
                "pred_objects": pred[g * n : (g + 1) * n],
            }
            for g in range(len(modes))
        ]

    def _add_losses(self, out, logits, targets, info, rows, train, nav_loss, branch_loss, og_loss) -> None:
        """Add one step's summed cross-entropies with the demonstrator to each training mode's entries of the three
        lists (in place): the fused logits, the two branches' own (``loss.branch_weight``), the objects (REVERIE)."""
        dev = self.device
        tgt = torch.as_tensor(targets, device=dev)
        both = self.cfg.loss.branch_weight > 0 and "pano" in out and "bsg" in out
        og_t = torch.as_tensor(info["obj_target"], device=dev) if "objects" in out else None
        for g in range(len(train)):
            if not train[g]:
                continue
            sel = np.flatnonzero(rows == g)
            if len(sel) == 0:
                continue
            # the rows of one mode only (a single rollout): no selection
            idx = None if len(sel) == len(rows) else torch.as_tensor(sel, device=dev)
            t = _rows(tgt, idx)
            nav_loss[g] = nav_loss[g] + F.cross_entropy(_rows(logits, idx), t, reduction="sum")
            if both:
                branch_loss[g] = (
                    branch_loss[g]
                    + F.cross_entropy(_rows(out["pano"], idx).float(), t, reduction="sum")
                    + F.cross_entropy(_rows(out["bsg"], idx).float(), t, reduction="sum")
                )
            if og_t is not None:
                ot = _rows(og_t, idx)
                if (ot >= 0).any():
                    og_loss[g] = og_loss[g] + F.cross_entropy(
                        _rows(out["objects"], idx).float()[ot >= 0], ot[ot >= 0], reduction="sum"
                    )

    @staticmethod
    def _choose(probs, targets, rows, modes, sizes) -> list[int]:
        """Each active row's map-space choice by its mode: the demonstrator's target (teacher), a sample of the
        policy (sample), the best (argmax). A mode's rows are drawn from as a rollout of their own would draw: one
        draw over them, their columns only (1 + their largest map; ``sizes``: the map size of each active row)."""
        choice = list(targets)
        for g, mode in enumerate(modes):
            sel = np.flatnonzero(rows == g)
            if len(sel) == 0 or mode == "teacher":
                continue
            width = 1 + max(sizes[i] for i in sel)
            part = _rows(probs, None if len(sel) == len(rows) else torch.as_tensor(sel, device=probs.device))
            part = part[:, :width]
            picked = (torch.distributions.Categorical(probs=part).sample() if mode == "sample"
                      else part.argmax(dim=-1)).tolist()
            for i, c in zip(sel, picked):
                choice[i] = c
        return choice

    def _record(self, out, s, active, maps, obs, probs) -> None:
        """One step of every ``active`` episode into :attr:`trace` (numpy copies, row i of the batched tensors for
        episode ``active[i]``): where the agent is, its map (nodes, positions, visited flags, edges), the candidates
        (map nodes), the map-space scores (stop first, 1 + len(map) entries) and the BSG grid scores (Q,)."""
        cand_mask, cand_node = s["cand_mask"].cpu().numpy(), s["cand_node"].cpu().numpy()
        rows = {"probs": probs.cpu().numpy()}
        for key in ("logits", "pano", "bsg", "grid"):
            if key in out:
                rows[key] = out[key].detach().float().cpu().numpy()
        pool = None
        if "pool_w" in s:
            pool = s["pool_idx"].cpu().numpy(), s["pool_w"].cpu().numpy()
        for i, b in enumerate(active):
            tmap, k = maps[b], int(cand_mask[i].sum())
            n = 1 + len(tmap)  # stop + the map's nodes; the batch pads to its largest map
            step = {
                "viewpoint": obs.viewpoints[b],
                "position": obs.position[b].copy(),
                "heading": float(obs.heading[b]),
                "map_ids": list(tmap.ids),
                "map_positions": np.stack(tmap.positions),
                "visited": list(tmap.visited),
                "edges": tmap.edges,
                "cand_nodes": (cand_node[i, :k] - 1).tolist(),
            }
            for key, value in rows.items():
                step[key] = value[i] if key == "grid" else value[i, :n]
            if pool is not None:
                step["pool_idx"], step["pool_w"] = pool[0][i, :k], pool[1][i, :k]
            self.trace.setdefault(b, []).append(step)

    # -- per-viewpoint caches ---------------------------------------------------------------------------------------
    def _viewpoint_geometry(self, key, position, cand_position) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(1 + k, n) nearest cells of the node and of its k candidates (Eq. 3), (k, n) pooling cells and weights
        (Eq. 7-8) of the viewpoint ``key``: fixed by the world, computed once."""
        geo = self._geometry.get(key)
        if geo is None:
            if len(self._geometry) >= CACHE_LIMIT:
                self._geometry.clear()
            p = self.cfg.policy
            offsets = np.concatenate([np.zeros((1, 2)), cand_position[:, :2] - position[:2]])
            near = nearest_cells(self.cells, offsets, p.node_cells)
            idx = np.zeros((0, p.node_cells), dtype=np.int64)
            w = np.zeros((0, p.node_cells), dtype=np.float32)
            if len(cand_position):
                idx, w = pooling_weights(
                    self.cells, offsets[1:], p.node_cells, p.pooling, p.gaussian_var, p.gaussian_unit
                )
            geo = self._geometry[key] = (near, idx, np.asarray(w, dtype=np.float32))
        return geo

    def _view_directions(self, obs, b: int, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(V, 4) angle features of the panorama's views relative to the agent, (k,) the view nearest each candidate,
        for episode ``b``'s viewpoint and heading: fixed by the two, computed once."""
        key = (obs.scans[b], obs.viewpoints[b], float(obs.heading[b]), float(obs.elevation[b]))
        hit = self._directions.get(key)
        if hit is None:
            if len(self._directions) >= CACHE_LIMIT:  # start headings are per episode: bound the cache
                self._directions.clear()
            angles = np.asarray(self.stores.pano.angles(*key[:2]), dtype=np.float64)
            va = angle_features(wrap_angle(angles[:, 0] - obs.heading[b]), angles[:, 1])
            cview = nearest_direction(
                angles, obs.cand_heading[b, :k] + obs.heading[b], obs.cand_elevation[b, :k] + obs.elevation[b]
            )
            hit = self._directions[key] = (va, np.asarray(cview, dtype=np.int64))
        return hit

    # -- inputs of one step -----------------------------------------------------------------------------------------
    def _inputs(self, obs, active, maps, banks, prev_bev, prev_pos, t, autocast):
        """The model's inputs of step ``t`` for the ``active`` episodes (and the map updates of the step), assembled
        for the batch at once; see the module docstring. Returns ``(s, info)``: the step's tensors and, per active
        episode, its current node (``here``) and REVERIE's object ids and target."""
        step = self._candidates(obs, active, maps, t)
        s = {
            "cand_mask": self._t(step.cand_mask, torch.bool),
            "cand_node": self._t(step.cand_node, torch.long),
            "cand_visited": self._t(step.cand_visited, torch.bool),
            "cand_angles": self._t(step.cand_angles),
            "progress": self._t(np.full((len(active), 1), (t + 1) / self.budget, dtype=np.float32)),
        }
        info = {"here": step.here, "obj_ids": [[] for _ in active], "obj_target": [-100] * len(active)}
        ctx = autocast() if autocast is not None else torch.autocast(self.device.type, enabled=False)
        if self.model.use_pano:
            s.update(self._pano_inputs(obs, step, banks["pano"], ctx))
        if self.model.use_bsg:
            s.update(self._bsg_inputs(obs, step, banks["bsg"], prev_bev, prev_pos, ctx))
        s.update(self._map_inputs(obs, step, banks, t))
        if self.stores.objects is not None and hasattr(self.model, "obj_proj"):
            s.update(self._object_inputs(obs, step, info))
        return s, info

    def _candidates(self, obs, active, maps, t) -> _Step:
        """Visit each active episode's viewpoint in its map (its candidates become observed nodes) and lay the
        candidates out as (A, K) arrays."""
        act = np.asarray(active, dtype=np.int64)
        tmaps = [maps[b] for b in active]
        here, cand_nodes = [], []
        for b, tmap in zip(active, tmaps):
            cands = obs.cand_viewpoints[b]
            i, cn = tmap.visit(obs.viewpoints[b], obs.position[b], t + 1, cands, obs.cand_position[b, : len(cands)])
            here.append(i)
            cand_nodes.append(np.asarray(cn, dtype=np.int64))
        A = len(active)
        ks = np.array([len(c) for c in cand_nodes], dtype=np.int64)
        K = max(1, int(ks.max()))
        cand_mask = np.arange(K)[None] < ks[:, None]
        cand_node = np.zeros((A, K), dtype=np.int64)
        cand_visited = np.zeros((A, K), dtype=bool)
        if cand_mask.any():  # row-major order of the mask = the episodes' candidates concatenated
            cand_node[cand_mask] = np.concatenate(cand_nodes) + 1
            cand_visited[cand_mask] = np.concatenate([np.asarray(m.visited)[c] for m, c in zip(tmaps, cand_nodes)])
        heading, elevation = _columns(obs.cand_heading[act], K), _columns(obs.cand_elevation[act], K)
        cand_angles = np.where(cand_mask[..., None], angle_features(heading, elevation), 0.0).astype(np.float32)
        keys = [(obs.scans[b], obs.viewpoints[b]) for b in active]
        return _Step(active, act, tmaps, here, keys, ks, K, cand_mask, cand_node, cand_visited, cand_angles)

    def _pano_inputs(self, obs, step: _Step, bank, ctx) -> dict:
        """Panoramic views -> encoded views; the node features of the panoramic branch (into ``bank``)."""
        A, K, ks = len(step.active), step.K, step.ks
        feats = [np.asarray(self.stores.pano.get(*k)) for k in step.keys]
        dirs = [self._view_directions(obs, b, k) for b, k in zip(step.active, ks)]
        vs = np.array([len(f) for f in feats], dtype=np.int64)
        V = int(vs.max())
        vmask = np.arange(V)[None] < vs[:, None]
        cview = np.zeros((A, K), dtype=np.int64)
        if (vs == V).all():
            vf, va = np.stack(feats).astype(np.float32), np.stack([d[0] for d in dirs])
        else:
            vf = np.zeros((A, V, feats[0].shape[1]), dtype=np.float32)
            va = np.zeros((A, V, 4), dtype=np.float32)
            for i in range(A):
                vf[i, : vs[i]], va[i, : vs[i]] = feats[i], dirs[i][0]
        cview[step.cand_mask] = np.concatenate([d[1] for d in dirs])
        with ctx:
            views = self.model.encode_views(self._t(vf), self._t(va))
        if vmask.all():
            pooled = views.mean(1)
        else:
            pooled = torch.stack([views[i, : vs[i]].mean(0) for i in range(A)])
        # bank rows: the A pooled panoramas, then the A x V views; a node is observed by its pooled panorama
        # when visited, by the view nearest it when an unvisited candidate
        first = bank.add(torch.cat([pooled, views.reshape(A * V, -1)]))
        rows = first + A + np.arange(A)[:, None] * V + cview
        self._observe(step.tmaps, "pano", step.here, first + np.arange(A), step.cand_node - 1, rows, step.unvisited)
        return {"views": views, "view_mask": self._t(vmask, torch.bool), "cand_view": self._t(cview, torch.long)}

    def _bsg_inputs(self, obs, step: _Step, bank, prev_bev, prev_pos, ctx) -> dict:
        """BEV -> the updated BEV (Eq. 2, from the previous step's), the node embeddings of the BSG branch (Eq. 3,
        into ``bank``) and the candidates' pooling weights; ``prev_bev`` / ``prev_pos`` are updated in place."""
        p, active, act, ks, K = self.cfg.policy, step.active, step.act, step.ks, step.K
        A = len(active)
        bev = self._t(np.stack([np.asarray(self.stores.bev.get(*k)) for k in step.keys]).astype(np.float32))
        Q = bev.shape[1]
        has_prev = np.array([prev_bev[b] is not None for b in active])
        prev, overlap = None, None
        if has_prev.any() and p.bev_update:
            d = self.model.cfg.model.hidden
            prev = torch.stack([prev_bev[b] if prev_bev[b] is not None else bev.new_zeros(Q, d) for b in active])
            shift = np.zeros((A, 2))
            shift[has_prev] = obs.position[act[has_prev], :2] - np.stack([prev_pos[b][:2] for b in act[has_prev]])
            new_in_old, old_in_new = overlap_masks(self.cells, shift, self.extent)
            new_in_old &= has_prev[:, None]
            overlap = self._t(new_in_old, torch.bool)[:, :, None] & self._t(old_in_new, torch.bool)[:, None, :]
        with ctx:
            cells = self.model.encode_bev(bev, prev, overlap)
        for b, c in zip(active, cells.unbind(0)):
            prev_bev[b], prev_pos[b] = c, obs.position[b]
        geo = [
            self._viewpoint_geometry(key, obs.position[b], obs.cand_position[b, :k])
            for key, b, k in zip(step.keys, active, ks)
        ]
        n = p.node_cells
        near = np.zeros((A, K + 1, n), dtype=np.int64)
        pool_idx = np.zeros((A, K, n), dtype=np.int64)
        pool_w = np.zeros((A, K, n), dtype=np.float32)
        near[np.arange(K + 1)[None] <= ks[:, None]] = np.concatenate([g[0] for g in geo])
        if step.cand_mask.any():
            pool_idx[step.cand_mask] = np.concatenate([g[1] for g in geo])
            pool_w[step.cand_mask] = np.concatenate([g[2] for g in geo])
        near += np.arange(A)[:, None, None] * Q  # rows of the flattened (A * Q, D) cells
        flat = self._t(near.ravel(), torch.long)
        emb = cells.reshape(A * Q, -1)[flat].view(A, K + 1, n, -1).mean(dim=-2)  # Eq. 3
        # bank rows: (A, 1 + K) embeddings; a node is observed by its own when visited or an unvisited candidate
        first = bank.add(emb.reshape(A * (K + 1), -1))
        rows = first + np.arange(A)[:, None] * (K + 1)
        self._observe(step.tmaps, "bsg", step.here, rows[:, 0], step.cand_node - 1, rows + 1 + np.arange(K),
                      step.unvisited)
        return {"bev": cells, "pool_idx": self._t(pool_idx, torch.long), "pool_w": self._t(pool_w)}

    def _map_inputs(self, obs, step: _Step, banks, t) -> dict:
        """The map: node features of each branch, position features, visited flags, pairwise graph distances."""
        tmaps, act, here, A = step.tmaps, step.act, step.here, len(step.active)
        sizes = np.array([len(m) for m in tmaps], dtype=np.int64)
        N = int(sizes.max())
        node_mask = np.arange(N)[None] < sizes[:, None]
        positions = np.zeros((A, N, 3))
        visited = np.zeros((A, N), dtype=bool)
        last = np.zeros((A, N), dtype=np.int64)
        for i, m in enumerate(tmaps):
            positions[i, : sizes[i]], visited[i, : sizes[i]], last[i, : sizes[i]] = m.positions, m.visited, m.last_step
        dist = batch_distances(tmaps, N)
        dist = np.where(np.isfinite(dist), dist, 3 * DIST_SCALE) / DIST_SCALE
        pair = np.zeros((A, N + 1, N + 1), dtype=np.float32)
        pair[:, 1:, 1:] = np.where(node_mask[:, :, None] & node_mask[:, None, :], dist, 0.0)
        if self.cfg.policy.stop_at_current:  # the stop token's row and column: the current node's graph distances
            pair[:, 0, 1:] = pair[:, 1:, 0] = np.where(node_mask, dist[np.arange(A), here], 0.0)
        delta = positions - obs.position[act][:, None]
        h, e = heading_elevation(delta)
        node_pos = np.zeros((A, N, 7), dtype=np.float32)
        node_pos[..., :4] = angle_features(wrap_angle(h - obs.heading[act][:, None]), e)
        node_pos[..., 4] = np.linalg.norm(delta, axis=-1) / DIST_SCALE
        node_pos[..., 5] = dist[np.arange(A), here]
        node_pos[..., 6] = np.where(visited, (t + 1 - last) / DIST_SCALE, 0.0)
        node_pos[~node_mask] = 0.0
        s = {
            "node_mask": self._t(node_mask, torch.bool),
            "node_visited": self._t(visited, torch.bool),
            "node_pos": self._t(node_pos),
            "pair_dist": self._t(pair),
        }
        model = self.model
        for branch, key, used in (("pano", "pano_nodes", model.use_pano), ("bsg", "bsg_nodes", model.use_bsg)):
            if used:
                s[key] = node_features(tmaps, branch, banks[branch], N)
        return s

    def _object_inputs(self, obs, step: _Step, info) -> dict:
        """REVERIE's candidate objects at each active episode's viewpoint; their ids and the target's index go into
        ``info``."""
        model, A = self.model, len(step.active)
        objs = [self.stores.objects.get(*k) for k in step.keys]
        meta = [self.stores.objects.objects(*k) for k in step.keys]
        M = max(1, max(len(o) for o in objs))
        of = np.zeros((A, M, objs[0].shape[1] if len(objs[0].shape) == 2 else 1), dtype=np.float32)
        oa = np.zeros((A, M, 4), dtype=np.float32)
        om = np.zeros((A, M), dtype=bool)
        oc = np.zeros((A, M), dtype=np.int64)
        for i, b in enumerate(step.active):
            m = len(objs[i])
            if m == 0:
                continue
            obj_ids, ang = meta[i][0], meta[i][1]
            of[i, :m], om[i, :m], oc[i, :m] = objs[i], True, meta[i][2]
            oa[i, :m] = angle_features(wrap_angle(ang[:, 0] - obs.heading[b]), ang[:, 1])
            info["obj_ids"][i] = [int(x) for x in obj_ids]
            target = obs_episode_obj(self.env, b)
            if target is not None and target in info["obj_ids"][i]:
                info["obj_target"][i] = info["obj_ids"][i].index(target)
        s = {"obj_feats": self._t(of), "obj_angles": self._t(oa), "obj_mask": self._t(om, torch.bool)}
        if hasattr(model, "obj_class"):  # the store's -1 (none of the 17 classes) -> the embedding's last row
            s["obj_classes"] = self._t(np.where(oc < 0, model.obj_class.num_embeddings - 1, oc), torch.long)
        return s

    @staticmethod
    def _observe(tmaps, branch, here, here_rows, cand, cand_rows, unvisited) -> None:
        """Record each map's observations of the step: its node (bank row ``here_rows[i]``) and its unvisited
        candidates (nodes ``cand[i]``, rows ``cand_rows[i]`` where ``unvisited[i]``)."""
        for i, tmap in enumerate(tmaps):
            u = unvisited[i]
            tmap.observe(
                branch, np.concatenate([[here[i]], cand[i, u]]), np.concatenate([[here_rows[i]], cand_rows[i, u]])
            )


def _rows(x: torch.Tensor, idx: torch.Tensor | None) -> torch.Tensor:
    """``x[idx]``, or ``x`` itself when ``idx`` is None (every row)."""
    return x if idx is None else x[idx]


def _columns(x: np.ndarray, k: int) -> np.ndarray:
    """The first ``k`` columns of (A, K') ``x``, zero-padded when K' < k."""
    if x.shape[1] >= k:
        return x[:, :k]
    return np.pad(x, ((0, 0), (0, k - x.shape[1])))


def obs_episode_obj(env: NavEnv, b: int):
    return env.episodes[b].obj_id
