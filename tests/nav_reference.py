"""The navigator's per-episode input assembly as it was before batching (bsg/navigator/agent.py and topomap.py of
the parent commit, code unchanged, only reformatted), the reference the batched assembly must equal:
``ReferenceAgent`` runs the same rollouts as :class:`bsg.navigator.agent.Agent` with per-episode, per-node Python
loops (a TopoMap that stacks tensors per node, scipy per map, the demonstrator's loop over nodes)."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from scipy.sparse.csgraph import shortest_path

from bsg.nav.data import Episode
from bsg.nav.env import NavEnv
from bsg.nav.graph import heading_elevation, wrap_angle
from bsg.navigator.agent import DIST_SCALE, Stores, angle_features, nearest_direction
from bsg.navigator.bsg_ops import node_embeddings, overlap_masks, pooling_weights
from bsg.navigator.model import TextMemory


class TopoMap:
    """The map of one episode; node 0 of every array is the first node added (the start)."""

    def __init__(self):
        self.ids: list[str] = []
        self.index: dict[str, int] = {}
        self.positions: list[np.ndarray] = []
        self.visited: list[bool] = []
        self.last_step: list[int] = []  # the step the node was last visited (0 when never)
        self.feats: dict[str, list[list[torch.Tensor]]] = {"pano": [], "bsg": []}
        self.stop_scores: dict[str, float] = {}
        self._edges: dict[tuple[int, int], float] = {}

    def __len__(self) -> int:
        return len(self.ids)

    def node(self, vp: str, position) -> int:
        """The index of ``vp``, added (unvisited, no features) when new."""
        i = self.index.get(vp)
        if i is None:
            i = self.index[vp] = len(self.ids)
            self.ids.append(vp)
            self.positions.append(np.asarray(position, dtype=np.float64))
            self.visited.append(False)
            self.last_step.append(0)
            for lists in self.feats.values():
                lists.append([])
        return i

    def visit(self, vp: str, position, step: int, candidates, cand_positions) -> tuple[int, list[int]]:
        """Mark ``vp`` visited at ``step``, add its candidates and the edges to them; (node, candidate nodes)."""
        i = self.node(vp, position)
        self.visited[i], self.last_step[i] = True, step
        cands = []
        for c, p in zip(candidates, cand_positions):
            j = self.node(c, p)
            self._edges[(min(i, j), max(i, j))] = float(np.linalg.norm(self.positions[i] - self.positions[j]))
            cands.append(j)
        return i, cands

    def add_feature(self, branch: str, node: int, feature: torch.Tensor) -> None:
        self.feats[branch][node].append(feature)

    def features(self, branch: str) -> torch.Tensor:
        """(N, D) the mean of each node's observed features (every node has at least one once observed)."""
        return torch.stack([torch.stack(f).mean(0) for f in self.feats[branch]])

    def distances(self) -> np.ndarray:
        """(N, N) shortest-path lengths through the edges seen so far (metres)."""
        n = len(self.ids)
        dense = np.zeros((n, n))
        for (i, j), w in self._edges.items():
            dense[i, j] = dense[j, i] = max(w, 1e-6)
        return shortest_path(dense, method="D", directed=False)


def demonstrator_target(ep: Episode, graph, tmap: TopoMap, here: int, r4r: bool) -> int:
    """Map-space target (0 = stop, else 1 + node index) of the pseudo-interactive demonstrator."""
    cur = graph.index[tmap.ids[here]]
    if r4r:
        ref = graph.indices(ep.path)
        reached = [k for k, r in enumerate(ref) if r == cur]
        if reached and reached[-1] == len(ref) - 1:
            return 0
        if reached:
            goal = ref[reached[-1] + 1]
        else:  # off the path: head for the reference viewpoint nearest to here
            goal = ref[int(np.argmin(graph.dist[cur, ref]))]
    else:
        goal = graph.index[ep.goal]
        if cur == goal:
            return 0
    best, best_d = 0, np.inf
    for j, vp in enumerate(tmap.ids):
        if tmap.visited[j]:
            continue
        g = graph.index[vp]
        d = graph.dist[cur, g] + graph.dist[g, goal]
        if d < best_d:
            best, best_d = j + 1, d
    return best


class ReferenceAgent:
    """Runs ``model`` on batches of episodes; see the module docstring."""

    def __init__(self, model, cfg, env: NavEnv, tokenizer, stores: Stores, device, r4r: bool = False, budget: int = 15):
        self.model, self.cfg, self.env, self.tok, self.stores = model, cfg, env, tokenizer, stores
        self.device, self.r4r, self.budget = torch.device(device), r4r, budget
        self.trace: list | None = None  # a list: every step of the batch's first episode is recorded (show-nav)
        if model.use_bsg:
            self.cells = np.asarray(stores.bev.cell_centres, dtype=np.float64)

    def _t(self, x, dtype=torch.float32):
        return torch.as_tensor(np.asarray(x), dtype=dtype, device=self.device)

    def rollout(self, episodes: list[Episode], mode: str, autocast=None) -> dict:
        """``mode``: teacher | sample | argmax. Returns ``loss`` (sum over steps of the cross-entropy with the
        demonstrator, / batch; 0 for argmax), ``og_loss``, ``steps``, the submission ``entries``, ``pred_objects``."""
        model, p, dev = self.model, self.cfg.policy, self.device
        train = mode != "argmax"
        env = self.env
        obs = env.reset(episodes)
        B = len(episodes)
        ids, mask = self.tok.encode([ep.instruction for ep in episodes], self.cfg.model.max_text_len)
        ctx = autocast() if autocast is not None else torch.autocast(dev.type, enabled=False)
        with ctx:
            text_all = model.encode_text(self._t(ids, torch.long), self._t(mask, torch.bool))
        text_mask_all = self._t(mask, torch.bool)
        maps = [TopoMap() for _ in range(B)]
        prev_bev: list = [None] * B
        prev_pos: list = [None] * B
        obj_pred: list[dict[int, int]] = [{} for _ in range(B)]
        nav_loss = torch.zeros((), device=dev)
        og_loss = torch.zeros((), device=dev)
        branch_loss = torch.zeros((), device=dev)
        n_steps = 0
        for t in range(self.budget + 2):
            active = [b for b in range(B) if not obs.done[b]]
            if not active:
                break
            if t >= self.budget:  # the step limit: return to the best stop node (inference), else stop
                actions: list = [None] * B
                if not train and p.return_to_best:
                    for b in active:
                        here = maps[b].index[obs.viewpoints[b]]
                        best = max(maps[b].stop_scores, key=maps[b].stop_scores.get)
                        if best != maps[b].ids[here] and t == self.budget:
                            actions[b] = best
                obs = env.step(actions)
                continue
            s, info = self._inputs(obs, active, maps, prev_bev, prev_pos, t, text_all, autocast)
            text, text_mask = text_all[active], text_mask_all[active]
            ctx = autocast() if autocast is not None else torch.autocast(dev.type, enabled=False)
            with ctx:
                out = model.step(TextMemory(text, text_mask, {}), s)
            logits = out["logits"].float()
            targets = None
            if train:
                targets = [
                    demonstrator_target(
                        episodes[b], env.world.graph(episodes[b].scan), maps[b], info["here"][i], self.r4r
                    )
                    for i, b in enumerate(active)
                ]
                tgt = torch.as_tensor(targets, device=dev)
                nav_loss = nav_loss + F.cross_entropy(logits, tgt, reduction="sum")
                if self.cfg.loss.branch_weight > 0 and "pano" in out and "bsg" in out:
                    branch_loss = (
                        branch_loss
                        + F.cross_entropy(out["pano"].float(), tgt, reduction="sum")
                        + F.cross_entropy(out["bsg"].float(), tgt, reduction="sum")
                    )
                if "objects" in out:
                    og_t = torch.as_tensor(info["obj_target"], device=dev)
                    if (og_t >= 0).any():
                        og_loss = og_loss + F.cross_entropy(
                            out["objects"].float()[og_t >= 0], og_t[og_t >= 0], reduction="sum"
                        )
            n_steps += len(active)
            probs = torch.softmax(logits.detach(), dim=-1)
            if self.trace is not None and active[0] == 0:
                self._record(out, s, maps[0], obs, probs[0])
            if mode == "teacher":
                choice = targets
            elif mode == "sample":
                choice = torch.distributions.Categorical(probs=probs).sample().tolist()
            else:
                choice = probs.argmax(dim=-1).tolist()
            actions = [None] * B
            for i, b in enumerate(active):
                tmap = maps[b]
                here = info["here"][i]
                tmap.stop_scores[tmap.ids[here]] = float(probs[i, 0])
                if "objects" in out and info["obj_ids"][i]:
                    obj_pred[b][here] = info["obj_ids"][i][int(out["objects"][i, : len(info["obj_ids"][i])].argmax())]
                c = int(choice[i])
                actions[b] = None if c == 0 else tmap.ids[c - 1]
            obs = env.step(actions)
        pred = []
        for b in range(B):
            final = maps[b].index.get(env.trajectories()[b][-1][0])
            pred.append(obj_pred[b].get(final) if final is not None else None)
        scale = 1.0 / B
        return {
            "loss": nav_loss * scale,
            "branch_loss": branch_loss * scale,
            "og_loss": og_loss * scale,
            "steps": n_steps,
            "entries": env.submission(pred if self.stores.objects is not None else None),
            "pred_objects": pred,
        }

    def _record(self, out, s, tmap: TopoMap, obs, probs) -> None:
        """One step of episode 0 for ``bsg show-nav`` (numpy copies; first row of every batched tensor)."""
        k = int(s["cand_mask"][0].sum())
        step = {
            "viewpoint": obs.viewpoints[0],
            "position": obs.position[0].copy(),
            "map_ids": list(tmap.ids),
            "map_positions": np.stack(tmap.positions),
            "visited": list(tmap.visited),
            "cand_nodes": (s["cand_node"][0, :k] - 1).tolist(),
            "probs": probs.cpu().numpy(),
        }
        for key in ("logits", "pano", "bsg", "grid"):
            if key in out:
                step[key] = out[key][0].detach().float().cpu().numpy()
        if "pool_w" in s:
            step["pool_idx"], step["pool_w"] = s["pool_idx"][0, :k].cpu().numpy(), s["pool_w"][0, :k].cpu().numpy()
        self.trace.append(step)

    # -- inputs of one step -----------------------------------------------------------------------------------------
    def _inputs(self, obs, active, maps, prev_bev, prev_pos, t, text_all, autocast):
        model, p, dev = self.model, self.cfg.policy, self.device
        A = len(active)
        here, cand_nodes = [], []
        for b in active:
            cands = obs.cand_viewpoints[b]
            k = len(cands)
            i, cn = maps[b].visit(obs.viewpoints[b], obs.position[b], t + 1, cands, obs.cand_position[b, :k])
            here.append(i)
            cand_nodes.append(cn)
        K = max(1, max(len(c) for c in cand_nodes))
        N = max(len(maps[b]) for b in active)
        cand_mask = np.zeros((A, K), dtype=bool)
        cand_node = np.zeros((A, K), dtype=np.int64)
        cand_visited = np.zeros((A, K), dtype=bool)
        cand_angles = np.zeros((A, K, 4), dtype=np.float32)
        for i, b in enumerate(active):
            k = len(cand_nodes[i])
            cand_mask[i, :k] = True
            cand_node[i, :k] = np.asarray(cand_nodes[i]) + 1
            cand_visited[i, :k] = [maps[b].visited[j] for j in cand_nodes[i]]
            cand_angles[i, :k] = angle_features(obs.cand_heading[b, :k], obs.cand_elevation[b, :k])
        s = {
            "cand_mask": self._t(cand_mask, torch.bool),
            "cand_node": self._t(cand_node, torch.long),
            "cand_visited": self._t(cand_visited, torch.bool),
            "cand_angles": self._t(cand_angles),
            "progress": self._t(np.full((A, 1), (t + 1) / self.budget, dtype=np.float32)),
        }
        keys = [(obs.scans[b], obs.viewpoints[b]) for b in active]
        info = {"here": here, "obj_ids": [[] for _ in active], "obj_target": [-100] * A}
        ctx = autocast() if autocast is not None else torch.autocast(dev.type, enabled=False)
        # panoramic views -> encoded views, node features of the panoramic branch
        if model.use_pano:
            feats = [np.asarray(self.stores.pano.get(*k), dtype=np.float32) for k in keys]
            angles = [np.asarray(self.stores.pano.angles(*k), dtype=np.float64) for k in keys]
            V = max(len(f) for f in feats)
            vf = np.zeros((A, V, feats[0].shape[1]), dtype=np.float32)
            va = np.zeros((A, V, 4), dtype=np.float32)
            vmask = np.zeros((A, V), dtype=bool)
            cview = np.zeros((A, K), dtype=np.int64)
            for i, b in enumerate(active):
                v = len(feats[i])
                vf[i, :v], vmask[i, :v] = feats[i], True
                va[i, :v] = angle_features(wrap_angle(angles[i][:, 0] - obs.heading[b]), angles[i][:, 1])
                k = len(cand_nodes[i])
                cview[i, :k] = nearest_direction(
                    angles[i], obs.cand_heading[b, :k] + obs.heading[b], obs.cand_elevation[b, :k] + obs.elevation[b]
                )
            with ctx:
                views = model.encode_views(self._t(vf), self._t(va))
            s.update(views=views, view_mask=self._t(vmask, torch.bool), cand_view=self._t(cview, torch.long))
            for i, b in enumerate(active):
                maps[b].add_feature("pano", here[i], views[i, vmask[i]].mean(0))
                for j, node in enumerate(cand_nodes[i]):
                    if not maps[b].visited[node]:
                        maps[b].add_feature("pano", node, views[i, cview[i, j]])
        # BEV -> updated BEV, node embeddings of the BSG branch, pooling weights
        if model.use_bsg:
            bev = self._t(np.stack([np.asarray(self.stores.bev.get(*k), dtype=np.float32) for k in keys]))
            Q = bev.shape[1]
            has_prev = [prev_bev[b] is not None for b in active]
            prev, overlap = None, None
            if any(has_prev) and p.bev_update:
                d = self.model.cfg.model.hidden
                prev = torch.stack([prev_bev[b] if prev_bev[b] is not None else bev.new_zeros(Q, d) for b in active])
                ov = np.zeros((A, Q, Q), dtype=bool)
                for i, b in enumerate(active):
                    if has_prev[i]:
                        new_in_old, old_in_new = overlap_masks(self.cells, obs.position[b, :2] - prev_pos[b][:2])
                        ov[i] = new_in_old[:, None] & old_in_new[None, :]
                overlap = self._t(ov, torch.bool)
            with ctx:
                cells = model.encode_bev(bev, prev, overlap)
            pool_idx = np.zeros((A, K, p.node_cells), dtype=np.int64)
            pool_w = np.zeros((A, K, p.node_cells), dtype=np.float32)
            for i, b in enumerate(active):
                prev_bev[b], prev_pos[b] = cells[i], obs.position[b]
                k = len(cand_nodes[i])
                offsets = np.concatenate([np.zeros((1, 2)), obs.cand_position[b, :k, :2] - obs.position[b, :2]])
                emb = node_embeddings(cells[i], self.cells, offsets, p.node_cells)
                for j, node in enumerate([here[i]] + cand_nodes[i]):
                    if node == here[i] or not maps[b].visited[node]:
                        maps[b].add_feature("bsg", node, emb[j])
                if k:
                    idx, w = pooling_weights(
                        self.cells, offsets[1:], p.node_cells, p.pooling, p.gaussian_var, p.gaussian_unit
                    )
                    pool_idx[i, :k], pool_w[i, :k] = idx, w
            s.update(bev=cells, pool_idx=self._t(pool_idx, torch.long), pool_w=self._t(pool_w))
        # the map: node features, position features, visited flags, pairwise distances
        node_mask = np.zeros((A, N), dtype=bool)
        visited = np.zeros((A, N), dtype=bool)
        node_pos = np.zeros((A, N, 7), dtype=np.float32)
        pair = np.zeros((A, N + 1, N + 1), dtype=np.float32)
        for i, b in enumerate(active):
            tmap = maps[b]
            n = len(tmap)
            node_mask[i, :n] = True
            visited[i, :n] = tmap.visited
            dist = tmap.distances()
            dist = np.where(np.isfinite(dist), dist, 3 * DIST_SCALE) / DIST_SCALE
            pair[i, 1 : n + 1, 1 : n + 1] = dist
            delta = np.stack(tmap.positions) - obs.position[b]
            h, e = heading_elevation(delta)
            node_pos[i, :n, :4] = angle_features(wrap_angle(h - obs.heading[b]), e)
            node_pos[i, :n, 4] = np.linalg.norm(delta, axis=1) / DIST_SCALE
            node_pos[i, :n, 5] = dist[here[i]]
            node_pos[i, :n, 6] = [
                (t + 1 - st) / DIST_SCALE if v else 0.0 for st, v in zip(tmap.last_step, tmap.visited)
            ]
        s.update(
            node_mask=self._t(node_mask, torch.bool),
            node_visited=self._t(visited, torch.bool),
            node_pos=self._t(node_pos),
            pair_dist=self._t(pair),
        )
        for branch, key in (("pano", "pano_nodes"), ("bsg", "bsg_nodes")):
            if (branch == "pano" and model.use_pano) or (branch == "bsg" and model.use_bsg):
                rows = [maps[b].features(branch) for b in active]
                s[key] = torch.stack([F.pad(r, (0, 0, 0, N - len(r))) for r in rows])
        # objects (REVERIE)
        if self.stores.objects is not None and hasattr(model, "obj_proj"):
            objs = [self.stores.objects.get(*k) for k in keys]
            meta = [self.stores.objects.objects(*k) for k in keys]
            M = max(1, max(len(o) for o in objs))
            of = np.zeros((A, M, objs[0].shape[1] if len(objs[0].shape) == 2 else 1), dtype=np.float32)
            oa = np.zeros((A, M, 4), dtype=np.float32)
            om = np.zeros((A, M), dtype=bool)
            for i, b in enumerate(active):
                m = len(objs[i])
                if m == 0:
                    continue
                obj_ids, ang = meta[i][0], meta[i][1]
                of[i, :m], om[i, :m] = objs[i], True
                oa[i, :m] = angle_features(wrap_angle(ang[:, 0] - obs.heading[b]), ang[:, 1])
                info["obj_ids"][i] = [int(x) for x in obj_ids]
                target = obs_episode_obj(self.env, b)
                if target is not None and target in info["obj_ids"][i]:
                    info["obj_target"][i] = info["obj_ids"][i].index(target)
            s.update(obj_feats=self._t(of), obj_angles=self._t(oa), obj_mask=self._t(om, torch.bool))
        return s, info


def obs_episode_obj(env: NavEnv, b: int):
    return env.episodes[b].obj_id
