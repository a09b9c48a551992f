"""Shared run machinery: the precision choice, the wall-clock budget, the run record, config unions."""

from __future__ import annotations

import json
import socket

import pytest
import torch
import yaml

from bsg.det.config import load_config
from bsg.det.engine import train
from bsg.det.toy import ToyReader
from bsg.runtime import precision
from bsg.runtime.checkpoint import load_checkpoint
from bsg.runtime.distributed import DistInfo, loopback_interface
from bsg.runtime.trainer import Schedule, Trainer, Validation
from m3d2.errors import InputError

QUIET = {"progress": False, "echo": lambda s: None}


def test_precision_choice(monkeypatch):
    cpu = torch.device("cpu")
    assert precision.resolve_amp(True, cpu)[0] is True
    assert precision.resolve_amp(False, cpu)[0] is False
    monkeypatch.setattr(precision, "cpu_has_native_bf16", lambda: False)
    use, why = precision.resolve_amp("fastest", cpu)
    assert use is False and "no native bfloat16" in why  # emulated bfloat16 is never chosen
    monkeypatch.setattr(precision, "cpu_has_native_bf16", lambda: True)
    monkeypatch.setattr(precision, "probe_speedup", lambda device: 1.4)
    assert precision.resolve_amp("fastest", cpu)[0] is True
    use, why = precision.resolve_amp("auto", cpu)  # the default: float32 on any CPU, native bfloat16 or not
    assert use is False and "every CPU kind" in why
    monkeypatch.setattr(precision, "probe_speedup", lambda device: 0.98)
    assert precision.resolve_amp("fastest", cpu)[0] is False


def test_probe_measures_both_precisions():
    assert precision.probe_speedup(torch.device("cpu"), rounds=1) > 0


def test_amp_field_accepts_auto_and_rejects_other_strings():
    assert load_config("det_tiny", ["train.amp=auto"]).train.amp == "auto"
    assert load_config("det_tiny", ["train.amp=fastest"]).train.amp == "fastest"
    with pytest.raises(InputError, match="true, false, auto or fastest"):
        load_config("det_tiny", ["train.amp=fast"])


def test_time_budget_stops_the_run_and_is_recorded(tmp_path, monkeypatch):
    monkeypatch.setattr(precision, "cpu_has_native_bf16", lambda: False)
    reader = ToyReader({"train": 4, "val_unseen": 2}, image_size=(48, 64))
    cfg = load_config("det_tiny", ["train.max_steps=1000", "train.max_minutes=0.0001", "train.amp=auto"])
    summary = train(cfg, reader, tmp_path, **QUIET)
    assert summary["stopped_by"] == "time budget" and summary["step"] == 1
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["stopped_by"] == "time budget" and run["finished"] and run["precision"] == "float32"
    assert yaml.safe_load((tmp_path / "config.yaml").read_text())["train"]["amp"] is False  # resolved, stored
    assert (tmp_path / "best.pt").exists() and load_checkpoint(tmp_path / "last.pt")["step"] == 1
    log = [json.loads(x) for x in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert any("val/loss" in r for r in log)  # validated at the stop
    again = train(cfg, reader, tmp_path, resume=True, **QUIET)  # the budget is spent: nothing more to train
    assert again["step"] == 1 and again["stopped_by"] == "time budget"


def test_a_run_stopped_by_its_time_budget_continues_exactly_under_a_longer_one(tmp_path):
    torch.set_num_threads(1)
    reader = ToyReader({"train": 4, "val_unseen": 2}, image_size=(48, 64))
    run = ["model.dropout=0.1", "data.max_rotation=180", "data.mirror_prob=0.5", "train.max_steps=4"]  # draws RNG
    whole = load_config("det_tiny", run + ["train.max_minutes=0"])
    train(whole, reader, tmp_path / "a", **QUIET)
    short = train(load_config("det_tiny", run + ["train.max_minutes=0.0001"]), reader, tmp_path / "b", **QUIET)
    assert short["stopped_by"] == "time budget" and short["step"] == 1
    longer = train(whole, reader, tmp_path / "b", resume=True, **QUIET)  # only the budget changed: accepted
    assert longer["step"] == 4 and longer["stopped_by"] != "time budget"

    def curve(folder):
        return [(r["step"], r["loss"]) for r in map(json.loads, open(folder / "log.jsonl")) if "loss" in r]

    assert curve(tmp_path / "a") == curve(tmp_path / "b") and len(curve(tmp_path / "a")) == 4
    assert yaml.safe_load((tmp_path / "b" / "config.yaml").read_text())["train"]["max_minutes"] == 0
    other = load_config("det_tiny", run[:-1] + ["train.max_steps=6", "train.max_minutes=0"])
    refused = r"differs .*\(train\.max_steps\).*only train\.max_minutes, train\.until_flat may change"
    with pytest.raises(InputError, match=refused):
        train(other, reader, tmp_path / "b", resume=True, **QUIET)  # the schedule depends on max_steps: refused


class ScriptedTask:
    """A task whose validation metric at step s is ``curve[s]`` (higher is better), on a one-weight model."""

    def __init__(self, model, curve):
        self.model, self.curve = model, curve

    def train_step(self, step, autocast):
        loss = (self.model.weight - 1.0).pow(2).sum()
        return loss, {"loss": loss.item()}

    def log_fields(self):
        return {}

    def validate(self, step):
        return Validation({"val/sr": self.curve[step]}, "val/sr", True)

    def format_validation(self, record):
        return ", ".join(f"{k}={v:.2f}" for k, v in record.items())


def _scripted_trainer(folder, curve, **schedule):
    torch.manual_seed(0)
    model = torch.nn.Linear(1, 1, bias=False)
    opt = torch.optim.SGD(model.parameters(), lr=0.1)
    plan = Schedule(**{"max_steps": 40, "log_every": 2, "eval_every": 4, "ckpt_every": 8, **schedule})
    return Trainer(kind="nav", model=model, net=model, optimizer=opt,
                   scheduler=torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 1.0), task=ScriptedTask(model, curve),
                   schedule=plan, out=folder, info=DistInfo(0, 1, 0), config={"train": {"until_flat": 0}},
                   revision="test", device=torch.device("cpu"), **QUIET)  # fmt: skip


def test_the_plateau_stop_ends_a_run_once_its_best_lies_in_the_first_80_percent(tmp_path):
    """until_flat=8: validations every 4 steps; the best is at step 12 (rising until then), so the first validation
    from step 8 on with best <= 0.8 x step is 16 (12 <= 12.8); without the stop the run goes to max_steps."""
    curve = {s: min(s, 12) - 0.001 * max(0, s - 12) for s in range(0, 41, 4)}
    flat = _scripted_trainer(tmp_path / "flat", curve, until_flat=8).fit()
    assert flat["stopped_by"] == "flat" and flat["step"] == 16 and flat["best"]["step"] == 12 and flat["finished"]
    run = json.loads((tmp_path / "flat" / "run.json").read_text())
    assert run["stopped_by"] == "flat" and run["steps"] == 16
    assert load_checkpoint(tmp_path / "flat" / "last.pt")["step"] == 16  # checkpointed where it stopped
    late = _scripted_trainer(tmp_path / "late", curve, until_flat=32).fit()  # checked from 32 on only
    assert late["stopped_by"] == "flat" and late["step"] == 32
    whole = _scripted_trainer(tmp_path / "whole", curve).fit()
    assert whole["stopped_by"] == "max_steps" and whole["step"] == 40 and whole["best"]["step"] == 12
    rising = _scripted_trainer(tmp_path / "rising", {s: float(s) for s in range(0, 41, 4)}, until_flat=8).fit()
    assert rising["stopped_by"] == "max_steps" and rising["step"] == 40  # max_steps stays the cap

    # a run that went past its plateau without the stop, resumed with it at a validation step, ends there
    grown = tmp_path / "grown"
    _scripted_trainer(grown, curve, max_steps=20).fit()
    again = _scripted_trainer(grown, curve, until_flat=20)
    again.resume(grown / "last.pt")
    assert again.fit()["stopped_by"] == "flat" and again.step == 20
    with pytest.raises(InputError, match=r"'train.until_flat': expected >= 0"):
        load_config("det_tiny", ["train.until_flat=-1"])


def test_checkpoint_of_another_kind_or_format_is_refused(tmp_path):
    from bsg.runtime.checkpoint import save_checkpoint

    save_checkpoint(tmp_path / "nav.pt", kind="nav", config={})
    with pytest.raises(InputError, match="expected a detector"):
        load_checkpoint(tmp_path / "nav.pt", kind="det")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="not a bsg checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")


def test_table_files_of_another_split_keep_the_selection_table(tmp_path):
    from bsg.runtime.run import write_table_files

    def plot(result, path):
        with open(path, "wb") as f:
            f.write(b"\x89PNG" + result["split"].encode())

    def markdown(result):
        return f"# {result['table']} ({result['split']})\n"

    val = write_table_files({"table": "z", "split": "val_unseen"}, tmp_path, markdown, plot)
    test = write_table_files({"table": "z", "split": "test"}, tmp_path, markdown, plot)
    assert [p.name for p in val] == ["z.json", "z.md", "z.png"]
    assert [p.name for p in test] == ["z-test.json", "z-test.md", "z-test.png"]
    assert (tmp_path / "z.md").read_text() == "# z (val_unseen)\n"
    assert (tmp_path / "z-test.png").read_bytes() == b"\x89PNGtest"
    assert json.loads((tmp_path / "z.json").read_text())["split"] == "val_unseen"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in val + test)  # no temporary left


def test_a_loopback_master_puts_gloo_on_the_loopback_interface():
    """A master on 127.0.0.1 / ::1 / localhost: every rank is on this host, so gloo is told to use the loopback
    interface (not the one the hostname resolves to); any other master leaves gloo's own choice."""
    lo = loopback_interface("127.0.0.1")
    assert lo in {name for _, name in socket.if_nameindex()} and lo.startswith("lo")
    assert loopback_interface("localhost") == loopback_interface("::1") == loopback_interface("127.0.0.2") == lo
    assert loopback_interface("10.1.2.3") is None and loopback_interface("node7") is None
    assert loopback_interface("") is None
