"""The targets of the pretraining tasks as pure functions on arrays (no model, no I/O).

- :func:`mask_words`: MLM's input and labels. Each *word* token (not ``[CLS]``, ``[SEP]``, ``[PAD]``, ``[UNK]``,
  ``[MASK]``) is selected for prediction with probability ``prob``; a selected token becomes ``[MASK]`` (80 %),
  a random word token (10 %) or stays (10 %), BERT's rule as VLN-BERT / HAMT / DUET use it. Labels are the original
  ids at the selected positions, -100 elsewhere (``cross_entropy``'s ignore index).
- :func:`view_labels`: MRC's target, a real label distribution per panoramic view: each object of the viewpoint
  (object store: class id, world heading / elevation of its box centre) is assigned to the view whose direction is
  nearest its own (the angle between the two), and a view's target is the normalised histogram of the classes of
  its objects (the 17 classes of ``annotations/classes.csv``). A view with no object has no target.
- :func:`progress_target`: the progress monitor's target, the normalised remaining distance to the goal
  ``d(v, goal) / d(start, goal)`` over the scan's navigation graph (shortest-path metres), clipped to [0, 1]
  (1 at the start, 0 at the goal; 0 when the start is the goal).
- :func:`sample_steps`: the step t of each (instruction, BSG at t, topological map at t) sample, uniform over the
  reference path's viewpoints (the last one: the goal, where the action is stop), or the goal itself (OG).
"""

from __future__ import annotations

import numpy as np

from bsg.navigator.agent import nearest_direction

NUM_CLASSES = 17  # annotations/classes.csv
IGNORE = -100


def mask_words(
    ids: np.ndarray,
    mask: np.ndarray,
    special_ids,
    mask_id: int,
    word_ids: np.ndarray,
    prob: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """(B, L) token ids and (B, L) bool mask -> (masked ids (B, L), labels (B, L): the original id where selected,
    -100 elsewhere). ``word_ids`` are the ids a random replacement is drawn from (the vocabulary's word tokens)."""
    ids = np.asarray(ids, dtype=np.int64)
    words = np.asarray(mask, dtype=bool) & ~np.isin(ids, np.asarray(list(special_ids), dtype=np.int64))
    selected = words & (rng.random(ids.shape) < prob)
    labels = np.where(selected, ids, IGNORE)
    how = rng.random(ids.shape)
    out = ids.copy()
    out[selected & (how < 0.8)] = mask_id
    swap = selected & (how >= 0.8) & (how < 0.9)
    out[swap] = rng.choice(np.asarray(word_ids, dtype=np.int64), size=int(swap.sum()))
    return out, labels


def view_labels(
    view_angles: np.ndarray, obj_angles: np.ndarray, obj_classes: np.ndarray, num_classes: int = NUM_CLASSES
) -> tuple[np.ndarray, np.ndarray]:
    """(V, 2) view and (M, 2) object [heading, elevation] (radians, world frame), (M,) class ids ->
    ((V, num_classes) float32 label distributions (rows of labelled views sum to 1, others 0), (V,) labelled).
    Objects of class -1 (none of the 17: ``extract-objects --candidates bboxes``) label nothing."""
    view_angles = np.asarray(view_angles, dtype=np.float64).reshape(-1, 2)
    obj_angles = np.asarray(obj_angles, dtype=np.float64).reshape(-1, 2)
    classes = np.asarray(obj_classes, dtype=np.int64).ravel()
    known = classes >= 0
    obj_angles, classes = obj_angles[known], classes[known]
    counts = np.zeros((len(view_angles), num_classes))
    if len(classes):
        view = nearest_direction(view_angles, obj_angles[:, 0], obj_angles[:, 1])
        np.add.at(counts, (view, classes), 1.0)
    total = counts.sum(1)
    labelled = total > 0
    dist = np.where(labelled[:, None], counts / np.maximum(total, 1.0)[:, None], 0.0)
    return dist.astype(np.float32), labelled


def progress_target(dist: np.ndarray, here: int, start: int, goal: int) -> float:
    """``clip(dist[here, goal] / dist[start, goal], 0, 1)`` for the (N, N) shortest-path distances ``dist``;
    0 when the start is the goal."""
    total = float(dist[start, goal])
    if total <= 0.0:
        return 0.0
    return float(np.clip(dist[here, goal] / total, 0.0, 1.0))


def sample_steps(path_lengths, rng: np.random.Generator, at_goal: bool = False, limit: int | None = None) -> np.ndarray:
    """(B,) step t of each sample: uniform in [0, len - 1] over a path of ``len`` viewpoints, or ``len - 1`` (the
    goal) with ``at_goal``; at most ``limit - 1`` (the agent's action budget) when given."""
    n = np.asarray(path_lengths, dtype=np.int64)
    if limit is not None:
        n = np.minimum(n, limit)
    if at_goal:
        return n - 1
    return np.floor(rng.random(len(n)) * n).astype(np.int64)
