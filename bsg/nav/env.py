"""The batched navigation environment over nav graphs: the panoramic action space of R2R plus DUET-style global moves.

An action is a viewpoint id or ``None`` (stop). A viewpoint adjacent to the agent moves it along one edge; with
``global_moves`` any viewpoint of the agent's known graph (visited viewpoints and their neighbours) is reached
along the shortest path through known edges, one edge at a time, so the trajectory stays a valid edge-by-edge
walk (backtracking). Each call to :meth:`NavEnv.step` is one action; an episode stops by itself after
``max_actions`` actions. The agent faces the direction of its last edge (elevation 0), as after a panoramic move
in the simulator; the start heading is the episode's.

For the BSG map an observation carries the world position of the agent and of every candidate (metres, world
frame, z up) and ``(scan, viewpoint)`` keys into a :class:`~bsg.features.FeatureStore`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from bsg.nav.data import Episode
from bsg.nav.graph import ScanGraph, wrap_angle
from bsg.nav.world import NavWorld
from m3d2.errors import InputError


@dataclass(frozen=True)
class NavObservation:
    """The state of a batch of B episodes; K = the largest candidate count in the batch.

    position (B, 3) world metres; heading, elevation (B,) radians (simulator convention); steps (B,) actions taken;
    done (B,) stopped episodes (their candidate rows are empty). Candidates (navigable neighbours, ascending
    graph order): cand_viewpoints ids; cand_heading / cand_elevation (B, K) relative to the agent's heading /
    elevation, heading wrapped to [-pi, pi); cand_distance (B, K) metres; cand_position (B, K, 3) world metres;
    cand_mask (B, K) True for real candidates (padding is 0).
    """

    scans: tuple[str, ...]
    viewpoints: tuple[str, ...]
    position: np.ndarray
    heading: np.ndarray
    elevation: np.ndarray
    steps: np.ndarray
    done: np.ndarray
    cand_viewpoints: tuple[tuple[str, ...], ...]
    cand_heading: np.ndarray
    cand_elevation: np.ndarray
    cand_distance: np.ndarray
    cand_position: np.ndarray
    cand_mask: np.ndarray

    def __len__(self) -> int:
        return len(self.viewpoints)

    @property
    def keys(self) -> list[tuple[str, str]]:
        """Feature-store keys of the current viewpoints."""
        return list(zip(self.scans, self.viewpoints))

    @property
    def cand_keys(self) -> list[list[tuple[str, str]]]:
        """Feature-store keys of the candidates, one list per episode."""
        return [[(scan, vp) for vp in cands] for scan, cands in zip(self.scans, self.cand_viewpoints)]


@dataclass
class _State:
    episode: Episode
    graph: ScanGraph
    node: int
    heading: float
    elevation: float = 0.0
    steps: int = 0
    done: bool = False
    trajectory: list[tuple[int, float, float]] = field(default_factory=list)
    visited: set[int] = field(default_factory=set)
    known: set[int] = field(default_factory=set)  # visited and their neighbours


class NavEnv:
    """Batched episodes on the nav graphs of one :class:`~bsg.nav.world.NavWorld`."""

    def __init__(self, world: NavWorld, max_actions: int = 15, global_moves: bool = True):
        if max_actions < 1:
            raise InputError(f"max_actions must be >= 1, got {max_actions}")
        self.world = world
        self.max_actions = max_actions
        self.global_moves = global_moves
        self._states: list[_State] = []

    # -- episode control -------------------------------------------------------------------------------------------
    def reset(self, episodes: Sequence[Episode]) -> NavObservation:
        """Start a batch of episodes at their start viewpoints and headings."""
        if not episodes:
            raise InputError("reset needs at least one episode")
        self._states = []
        for ep in episodes:
            graph = self.world.graph(ep.scan)
            node = graph.index.get(ep.start)
            if node is None:
                raise InputError(f"instruction {ep.instr_id}: start '{ep.start}' is not a viewpoint of scan {ep.scan}")
            st = _State(episode=ep, graph=graph, node=node, heading=float(ep.heading))
            st.trajectory.append((node, st.heading, 0.0))
            self._visit(st, node)
            self._states.append(st)
        return self.observe()

    def step(self, targets: Sequence[str | None]) -> NavObservation:
        """Take one action per episode: a viewpoint id to move to, or None to stop (ignored for stopped episodes).

        Raises InputError naming the instruction and both viewpoints when a target is not a neighbour (and, with
        global moves, not in the agent's known graph).
        """
        if len(targets) != len(self._states):
            raise InputError(f"step got {len(targets)} actions for {len(self._states)} episodes")
        # validate every action before moving anyone, so a bad action leaves the batch unchanged
        routes = [None if st.done or t is None else self._route(st, t) for st, t in zip(self._states, targets)]
        for st, route in zip(self._states, routes):
            if st.done:
                continue
            if route is None:
                st.done = True
                continue
            for hop in route:
                self._move(st, hop)
            st.steps += 1
            if st.steps >= self.max_actions:
                st.done = True
        return self.observe()

    def _route(self, st: _State, target: str) -> list[int]:
        graph = st.graph
        here = graph.ids[st.node]
        j = graph.index.get(target)
        ep = st.episode
        if j is None:
            raise InputError(f"instruction {ep.instr_id}: '{target}' is not a viewpoint of scan {ep.scan}")
        if j == st.node:
            raise InputError(f"instruction {ep.instr_id}: moving from '{here}' to itself (stop with None)")
        if graph.has_edge(st.node, j):
            return [j]
        if self.global_moves and j in st.known:
            return nx.dijkstra_path(self._known_graph(st), st.node, j)[1:]
        kind = "neighbour or a known viewpoint" if self.global_moves else "navigable neighbour"
        raise InputError(f"instruction {ep.instr_id}: '{target}' is not a {kind} of '{here}'")

    def _visit(self, st: _State, node: int) -> None:
        if node not in st.visited:
            st.visited.add(node)
            st.known.add(node)
            st.known.update(st.graph.adjacency[node])

    @staticmethod
    def _known_graph(st: _State) -> nx.Graph:
        """The edges the agent has seen: those of its visited viewpoints (built in sorted order: stable ties)."""
        g, known = st.graph, nx.Graph()
        for i in sorted(st.visited):
            for j, k in st.graph.adjacency[i].items():
                known.add_edge(i, j, weight=float(g.nbr_length[k]))
        return known

    def _move(self, st: _State, node: int) -> None:
        k = st.graph.adjacency[st.node][node]
        st.heading, st.elevation = float(st.graph.nbr_heading[k]), 0.0
        st.node = node
        st.trajectory.append((node, st.heading, st.elevation))
        self._visit(st, node)

    # -- views -----------------------------------------------------------------------------------------------------
    def observe(self) -> NavObservation:
        """The current :class:`NavObservation` of the batch."""
        states = self._states
        b = len(states)
        spans = [(0, 0) if st.done else (int(st.graph.nbr_ptr[st.node]), int(st.graph.nbr_ptr[st.node + 1]))
                 for st in states]
        counts = np.array([hi - lo for lo, hi in spans], dtype=np.int64)
        k = int(counts.max(initial=0))
        rows = np.repeat(np.arange(b), counts)  # (M,) one entry per real candidate
        cols = np.arange(len(rows)) - np.repeat(np.cumsum(counts) - counts, counts)
        graphs = [st.graph for st in states]
        heading = np.array([st.heading for st in states])
        elevation = np.array([st.elevation for st in states])
        cand_idx = [g.nbr_idx[lo:hi] for g, (lo, hi) in zip(graphs, spans)]

        def scatter(values: list[np.ndarray], shape: tuple[int, ...]) -> np.ndarray:
            out = np.zeros((b, k, *shape))
            if len(rows):
                out[rows, cols] = np.concatenate(values)
            return out

        rel_heading = scatter([g.nbr_heading[lo:hi] for g, (lo, hi) in zip(graphs, spans)], ())
        rel_elevation = scatter([g.nbr_elevation[lo:hi] for g, (lo, hi) in zip(graphs, spans)], ())
        mask = np.zeros((b, k), dtype=bool)
        mask[rows, cols] = True
        return NavObservation(
            scans=tuple(st.episode.scan for st in states),
            viewpoints=tuple(g.ids[st.node] for g, st in zip(graphs, states)),
            position=np.array([g.positions[st.node] for g, st in zip(graphs, states)]).reshape(b, 3),
            heading=heading,
            elevation=elevation,
            steps=np.array([st.steps for st in states], dtype=np.int64),
            done=np.array([st.done for st in states], dtype=bool),
            cand_viewpoints=tuple(tuple(g.ids[j] for j in idx.tolist()) for g, idx in zip(graphs, cand_idx)),
            cand_heading=np.where(mask, wrap_angle(rel_heading - heading[:, None]), 0.0),
            cand_elevation=np.where(mask, rel_elevation - elevation[:, None], 0.0),
            cand_distance=scatter([g.nbr_length[lo:hi] for g, (lo, hi) in zip(graphs, spans)], ()),
            cand_position=scatter([g.positions[idx] for g, idx in zip(graphs, cand_idx)], (3,)),
            cand_mask=mask,
        )

    @property
    def episodes(self) -> list[Episode]:
        return [st.episode for st in self._states]

    @property
    def done(self) -> np.ndarray:
        return np.array([st.done for st in self._states], dtype=bool)

    def known_viewpoints(self, b: int) -> tuple[list[str], list[str]]:
        """(visited, frontier) viewpoint ids of episode ``b``, its global action space (frontier: seen, not visited)."""
        st = self._states[b]
        ids = st.graph.ids
        return [ids[i] for i in sorted(st.visited)], [ids[i] for i in sorted(st.known - st.visited)]

    def teacher_targets(self) -> list[str | None]:
        """Per episode, the next viewpoint on the shortest path to the goal (None when stopped, at the goal, or
        without a goal): the usual teacher action for R2R / REVERIE."""
        out: list[str | None] = []
        for st in self._states:
            ep = st.episode
            if st.done or not ep.has_goal:
                out.append(None)
                continue
            path = st.graph.shortest_path(st.node, st.graph.index[ep.goal])
            out.append(st.graph.ids[path[1]] if len(path) > 1 else None)
        return out

    def trajectories(self) -> list[list[tuple[str, float, float]]]:
        """Per episode, the visited ``(viewpoint, heading, elevation)`` sequence, one entry per edge walked."""
        return [[(st.graph.ids[n], h, e) for n, h, e in st.trajectory] for st in self._states]

    def submission(self, pred_obj_ids: Sequence[int | None] | None = None) -> list[dict]:
        """Entries of the official submission format; ``predObjId`` is added when ``pred_obj_ids`` is given."""
        out = []
        for b, (st, traj) in enumerate(zip(self._states, self.trajectories())):
            entry = {"instr_id": st.episode.instr_id, "trajectory": [[vp, h, e] for vp, h, e in traj]}
            if pred_obj_ids is not None:
                entry["predObjId"] = -1 if pred_obj_ids[b] is None else int(pred_obj_ids[b])
            out.append(entry)
        return out
