"""``studio train``: every preset runs a step on tiny data; torchrun with 2 gloo processes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from studio.cli import build_parser, main
from studio.errors import StudioError
from studio.commands.train import build_config
from studio.quality.network import NetworkQuality, model_from_checkpoint
from studio.quality.training import PRESETS
from studio.scene_io import save_scene

from .conftest import boxes_scene

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def scenes(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("scenes")
    for i in range(5):
        save_scene(boxes_scene(w=96, h=64, boxes=((10 + 8 * i, 10, 50 + 8 * i, 40, 0.9),), seed=i),
                   d / f"s{i}")
    return d


def test_cli_overrides_preset():
    args = build_parser().parse_args(["train", "x", "--preset", "cpu", "--epochs", "3", "--crop", "96x64"])
    cfg = build_config(args)
    assert cfg.epochs == 3 and cfg.crop_hw == (64, 96)
    assert cfg.optimizer == PRESETS["cpu"]["optimizer"] and cfg.batch_size == PRESETS["cpu"]["batch_size"]
    paper = build_config(build_parser().parse_args(["train", "x"]))
    assert (paper.optimizer, paper.lr, paper.batch_size, paper.epochs) == ("sgd", 1e-4, 16, 30)
    assert (paper.instance_balance, paper.height_scale, paper.peak_weight) == (0.0, 0.3, 0.0)
    tuned = build_config(build_parser().parse_args(
        ["train", "x", "--instance-balance", "0.5", "--height-scale", "0.1", "--peak-weight", "2",
         "--gray-dropout", "0.6", "--truth-weight", "0.8"]))
    assert (paper.labels.truth_weight, tuned.labels.truth_weight) == (0.0, 0.8)
    assert (tuned.instance_balance, tuned.height_scale, tuned.peak_weight) == (0.5, 0.1, 2.0)
    assert (paper.gray_dropout, tuned.gray_dropout) == (0.25, 0.6)
    for bad in (["--instance-balance", "2"], ["--peak-weight", "-1"], ["--peak-weight", "nan"],
                ["--gray-dropout", "1.5"], ["--truth-weight", "1.5"]):
        with pytest.raises(StudioError, match="invalid training setting"):
            build_config(build_parser().parse_args(["train", "x", *bad]))


@pytest.mark.slow
@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_every_preset_runs_a_step(preset, scenes, tmp_path):
    out, export = tmp_path / "run", tmp_path / "exported.pt"
    argv = ["train", str(scenes), "--preset", preset, "--out", str(out), "--batch-size", "2",
            "--max-steps", "1", "--quiet", "--export", str(export)]
    if preset == "cpu":  # keep the preset's optimiser and schedule, not its 640x400 frames
        argv += ["--size", "96x64", "--crop", "96x64"]
    if preset == "cameras":  # its fixed scale and bf16/fp32 switch, not its crop or real check
        argv += ["--crop", "96x64", "--no-real"]
    assert main(argv) == 0
    net = NetworkQuality.load(export)
    cfg = net.meta["training"]["config"]
    assert cfg["optimizer"] == (PRESETS[preset].get("optimizer", "sgd"))
    assert net.meta["training"]["n_train"] == 4 and net.meta["training"]["n_val"] == 1
    assert not list(out.glob("epoch*.pt"))  # only with --keep-epochs


@pytest.mark.slow
def test_keep_epochs_writes_one_checkpoint_per_finished_epoch(scenes, tmp_path):
    out = tmp_path / "run"
    argv = ["train", str(scenes), "--preset", "cpu", "--size", "96x64", "--crop", "96x64",
            "--batch-size", "2", "--epochs", "2", "--quiet", "--out", str(out), "--keep-epochs"]
    assert main(argv) == 0
    assert sorted(p.name for p in out.glob("epoch*.pt")) == ["epoch01.pt", "epoch02.pt"]
    (m1, meta1), (m2, meta2) = (model_from_checkpoint(out / f"epoch0{i}.pt") for i in (1, 2))
    assert (meta1["epoch"], meta2["epoch"]) == (1, 2) and meta1["step"] < meta2["step"]
    last, _ = model_from_checkpoint(out / "model_last.pt")
    w2, wl = dict(m2.named_parameters()), dict(last.named_parameters())
    assert all(bool((w2[k] == p).all()) for k, p in wl.items())  # epoch 2 is the last epoch
    assert any(bool((p != w2[k]).any()) for k, p in m1.named_parameters())


@pytest.mark.slow
def test_torchrun_two_gloo_processes(scenes, tmp_path):
    out = tmp_path / "ddp"
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "studio", "train", str(scenes), "--out", str(out), "--batch-size", "4",
           "--epochs", "2", "--optimizer", "adamw", "--lr", "1e-3", "--threads", "1", "--quiet"]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "1 process" not in proc.stderr and "2 process(es) on cpu" in proc.stderr
    net = NetworkQuality.load(out / "model_best.pt")
    assert net.meta["training"]["world_size"] == 2 and net.meta["step"] >= 1
    log = (out / "log.jsonl").read_text().splitlines()
    assert len(log) == 2  # one line per epoch, written by rank 0 only


@pytest.mark.slow
def test_fine_tuning_starts_from_a_checkpoint_and_real_scenes_are_logged(scenes, tmp_path):
    """--init loads the weights (one step barely moves them); --real logs grasps per scene."""
    first, second = tmp_path / "a.pt", tmp_path / "b.pt"
    base = ["train", str(scenes), "--preset", "cpu", "--size", "96x64", "--crop", "96x64",
            "--batch-size", "2", "--max-steps", "1", "--quiet", "--lr", "1e-9", "--lr-min", "0"]
    assert main(base + ["--out", str(tmp_path / "r1"), "--export", str(first)]) == 0
    real = tmp_path / "real"
    save_scene(boxes_scene(w=128, h=96, boxes=((20, 20, 90, 70, 0.9),), seed=9), real / "r0")
    assert main(base + ["--out", str(tmp_path / "r2"), "--export", str(second), "--init",
                        str(first), "--real", str(real), "--export-by", "real"]) == 0
    (a, _), (b, meta_b) = model_from_checkpoint(first), model_from_checkpoint(second)
    wa = dict(a.named_parameters())
    for name, p in b.named_parameters():
        assert (p - wa[name]).abs().max() < 1e-3, name
    import json

    rec = json.loads((tmp_path / "r2" / "log.jsonl").read_text().splitlines()[-1])
    assert set(rec["real"]) == {"r0"} and rec["real"]["r0"]["truth"] in ("instances", "background")
    assert rec["real"]["r0"]["grasps"] >= 0 and 0 <= rec["real_score"] <= 1
    assert meta_b["real"]["r0"] == rec["real"]["r0"]
