"""DistributedDataParallel on CPU: two gloo processes train a few steps and agree on the weights."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from studio.quality.training import TrainConfig, init_distributed, train_on_samples
from studio.quality.unet import QualityUNet, UNetConfig
from tests.serving import free_port

pytestmark = pytest.mark.slow

TINY = UNetConfig(decoder_channels=(32, 16, 16, 8, 8))


def _worker(rank: int, world: int, port: int, out: str) -> None:
    """One torchrun-like process: env vars, init, train 2 steps, dump its weights."""
    os.environ.update({"RANK": str(rank), "WORLD_SIZE": str(world), "LOCAL_RANK": str(rank),
                       "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port)})
    torch.set_num_threads(1)
    from tests.quality.test_training import _samples  # same tiny box scenes as the training tests

    samples = _samples(5)
    info = init_distributed()
    assert dist.is_initialized() and dist.get_backend() == "gloo" and info.world_size == world
    cfg = TrainConfig(out_dir=str(Path(out) / "run"), epochs=2, batch_size=4, lr=1e-2,
                      optimizer="sgd", momentum=0.9, crop_hw=(64, 96), model=TINY,
                      progress=False, max_steps=2)
    res = train_on_samples(samples[:4], samples[4:], cfg, info, log=lambda s: None)
    torch.save({k: v.detach().clone() for k, v in res["model"].state_dict().items()},
               Path(out) / f"rank{rank}.pt")
    torch.save(res["history"], Path(out) / f"hist{rank}.pt")
    dist.destroy_process_group()


def test_two_gloo_processes_agree(tmp_path):
    mp.spawn(_worker, args=(2, free_port(), str(tmp_path)), nprocs=2, join=True)
    a = torch.load(tmp_path / "rank0.pt", weights_only=True)
    b = torch.load(tmp_path / "rank1.pt", weights_only=True)
    for k in a:
        if a[k].is_floating_point() and "running" not in k:
            torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)  # DDP: identical
    torch.manual_seed(0)  # the run's seed: its initial weights
    init = QualityUNet(TINY).state_dict()
    trained = [k for k in a if a[k].is_floating_point() and not torch.equal(init[k], a[k])]
    assert len(trained) > 100  # the steps changed the weights
    saved = torch.load(tmp_path / "run" / "train_state.pt", weights_only=True)["model"]
    assert all(torch.equal(saved[k], a[k]) for k in a)  # rank 0 wrote the trained state
    h0 = torch.load(tmp_path / "hist0.pt", weights_only=True)
    h1 = torch.load(tmp_path / "hist1.pt", weights_only=True)
    assert h0[-1]["step"] == 2 and h0[-1]["val_loss"] == h1[-1]["val_loss"]  # reduced over ranks
    assert (tmp_path / "run" / "model_best.pt").is_file()
