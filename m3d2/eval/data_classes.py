"""Evaluation results: per class and threshold metrics, PR curves, and the run record; they round-trip
through ``serialize()`` / ``deserialize()`` and are what ``metrics_summary.json`` / ``metrics_details.json`` hold."""

from __future__ import annotations

from dataclasses import dataclass, field

from m3d2.eval.config import EvalConfig, threshold_key


@dataclass(frozen=True)
class ThresholdMetrics:
    """One class at one IoU threshold.

    ``ap``, ``ar`` are fractions in [0, 1], or None for a class without ground truth. The PR curve is given at
    the true positives only (the points where recall changes), in score order: ``recall[i]``,
    ``precision[i]`` and the detection ``score[i]`` of the i-th true positive; together with ``n_gt`` it
    determines the VOC all-point AP exactly.
    """

    threshold: float
    ap: float | None
    ar: float | None
    n_tp: int
    n_fp: int
    recall: tuple[float, ...] = ()
    precision: tuple[float, ...] = ()
    score: tuple[float, ...] = ()

    def __post_init__(self):
        if not (len(self.recall) == len(self.precision) == len(self.score) == self.n_tp):
            raise ValueError("PR curve arrays need one entry per true positive")

    def serialize(self) -> dict:
        return {
            "threshold": self.threshold,
            "ap": self.ap,
            "ar": self.ar,
            "n_tp": self.n_tp,
            "n_fp": self.n_fp,
            "recall": list(self.recall),
            "precision": list(self.precision),
            "score": list(self.score),
        }

    @classmethod
    def deserialize(cls, d: dict) -> ThresholdMetrics:
        return cls(
            d["threshold"], d["ap"], d["ar"], d["n_tp"], d["n_fp"],
            tuple(d["recall"]), tuple(d["precision"]), tuple(d["score"]),
        )  # fmt: skip


@dataclass(frozen=True)
class ClassMetrics:
    """One class: ground-truth and prediction counts and its metrics at each threshold (config order)."""

    name: str
    n_gt: int
    n_pred: int
    by_threshold: tuple[ThresholdMetrics, ...]

    @property
    def evaluated(self) -> bool:
        """False for a class without ground truth: it is excluded from the means (mmdet3d would give NaN)."""
        return self.n_gt > 0

    def at(self, threshold: float) -> ThresholdMetrics:
        for m in self.by_threshold:
            if m.threshold == threshold:
                return m
        raise KeyError(threshold)

    def serialize(self) -> dict:
        return {
            "name": self.name,
            "n_gt": self.n_gt,
            "n_pred": self.n_pred,
            "by_threshold": [m.serialize() for m in self.by_threshold],
        }

    @classmethod
    def deserialize(cls, d: dict) -> ClassMetrics:
        return cls(d["name"], d["n_gt"], d["n_pred"], tuple(ThresholdMetrics.deserialize(m) for m in d["by_threshold"]))


@dataclass(frozen=True)
class EvalResult:
    """The result of one evaluation: config, split, per-class metrics (config class order) and a record of the
    inputs (paths, checksums, row counts) and of dropped or ignored rows."""

    config: EvalConfig
    split: str
    classes: tuple[ClassMetrics, ...]
    inputs: dict = field(default_factory=dict)
    dropped: dict = field(default_factory=dict)
    ignored: dict = field(default_factory=dict)
    tp_errors: dict = field(default_factory=dict)  # {"distance": m, "per_class": m3d2.eval.algo.tp_errors(...)}

    @property
    def excluded_classes(self) -> list[str]:
        """Classes without ground truth in the split (left out of mAP/mAR)."""
        return [c.name for c in self.classes if not c.evaluated]

    def mean_ap(self, threshold: float) -> float:
        values = [c.at(threshold).ap for c in self.classes if c.evaluated]
        return sum(values) / len(values)

    def mean_ar(self, threshold: float) -> float:
        values = [c.at(threshold).ar for c in self.classes if c.evaluated]
        return sum(values) / len(values)

    def summary(self) -> dict:
        """The content of ``metrics_summary.json``: ``mAP@t``, ``mAR@t`` per threshold, ``per_class`` (evaluated
        classes), ``excluded_classes``, counts, and the config."""
        out: dict = {}
        for t in self.config.iou_thresholds:
            out[f"mAP@{threshold_key(t)}"] = self.mean_ap(t)
            out[f"mAR@{threshold_key(t)}"] = self.mean_ar(t)
        per_class = {}
        for c in self.classes:
            if not c.evaluated:
                continue
            entry = {}
            for m in c.by_threshold:
                entry[f"AP@{threshold_key(m.threshold)}"] = m.ap
                entry[f"AR@{threshold_key(m.threshold)}"] = m.ar
            per_class[c.name] = entry | {"n_gt": c.n_gt, "n_pred": c.n_pred}
        out["per_class"] = per_class
        out["excluded_classes"] = self.excluded_classes
        out["split"] = self.split
        out["n_gt"] = sum(c.n_gt for c in self.classes)
        out["n_pred"] = sum(c.n_pred for c in self.classes)
        out["eval_config"] = self.config.serialize()
        if self.tp_errors:
            out["tp_errors"] = self.tp_summary()
        return out

    def tp_summary(self) -> dict:
        """``distance``, ``mATE`` / ``mASE`` / ``mAOE`` (means over the classes with a true positive; None when no class
        has one) and ``per_class`` (``n_tp``, ``ATE``, ``ASE``, ``AOE``): :func:`m3d2.eval.algo.tp_errors`."""
        per_class = self.tp_errors["per_class"]
        out = {"distance": self.tp_errors["distance"]}
        for key in ("ATE", "ASE", "AOE"):
            values = [e[key] for e in per_class.values() if e[key] is not None]
            out[f"m{key}"] = sum(values) / len(values) if values else None
        return out | {"per_class": per_class}

    def serialize(self) -> dict:
        """The content of ``metrics_details.json``: everything, PR curves included."""
        return {
            "eval_config": self.config.serialize(),
            "split": self.split,
            "inputs": self.inputs,
            "dropped": self.dropped,
            "ignored": self.ignored,
            "classes": [c.serialize() for c in self.classes],
            **({"tp_errors": self.tp_errors} if self.tp_errors else {}),
        }

    @classmethod
    def deserialize(cls, d: dict) -> EvalResult:
        return cls(
            EvalConfig.deserialize(d["eval_config"]),
            d["split"],
            tuple(ClassMetrics.deserialize(c) for c in d["classes"]),
            d["inputs"],
            d["dropped"],
            d["ignored"],
            d.get("tp_errors", {}),
        )
