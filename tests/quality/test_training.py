"""Training: the weighted loss by hand, one and a few steps lower the loss, resume, split."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from studio.errors import StudioError
from studio.quality.dataset import QualityDataset, make_sample
from studio.quality.network import InferenceParams, NetworkQuality
from studio.quality.training import (TrainConfig, split_scenes, train_on_samples, weighted_mse)
from studio.quality.unet import QualityUNet, UNetConfig

from .conftest import boxes_scene

TINY = UNetConfig(decoder_channels=(32, 16, 16, 8, 8))


class TestWeightedMSE:
    def test_hand_computed(self):
        # One 1x4 image: M = [1, 0, 0, 0], L = [1, 0, 0, 0], Q = [0.5, 0.2, 0.0, 0.4]
        # E^2 = [.25, .04, 0, .16]; f = 1/4; MSE(M E) = .25/4; MSE((1-M) E) = .20/4
        # loss = 0.5/f * .0625 + 0.5/(1-f) * .05 = .125 + .0333.. = .158333..
        q = torch.tensor([[[[0.5, 0.2, 0.0, 0.4]]]])
        lab = torch.tensor([[[[1.0, 0.0, 0.0, 0.0]]]])
        m = torch.tensor([[[[1.0, 0.0, 0.0, 0.0]]]])
        assert float(weighted_mse(q, lab, m)) == pytest.approx(0.125 + 0.05 / 1.5, abs=1e-6)
        # fg_share 0.8: .8 * .25 + .2 * (.2 / 3)
        assert float(weighted_mse(q, lab, m, 0.8)) == pytest.approx(0.2 + 0.2 * 0.2 / 3, abs=1e-6)

    def test_batch_mean_of_per_image_weights(self):
        q = torch.zeros(2, 1, 2, 2)
        lab = torch.zeros(2, 1, 2, 2)
        lab[0, 0, 0, 0] = 1.0  # image 0: one object pixel with E = 1 -> 0.5 * 1
        m = torch.zeros(2, 1, 2, 2)
        m[0, 0, 0, 0] = 1.0
        lab[1, 0, 1, 1] = 0.5  # image 1: no objects, E^2 = .25 on one of 4 bg px -> .5 * .0625 / 1
        assert float(weighted_mse(q, lab, m)) == pytest.approx((0.5 + 0.5 * 0.0625) / 2, abs=1e-6)

    def test_weights_average_the_object_errors(self):
        # M = [2, 1, 0, 0]: object errors .25 and .04 averaged with weights 2:1 -> .18
        q = torch.tensor([[[[0.5, 0.8, 0.0, 0.4]]]])
        lab = torch.tensor([[[[1.0, 1.0, 0.0, 0.0]]]])
        m = torch.tensor([[[[2.0, 1.0, 0.0, 0.0]]]])
        assert float(weighted_mse(q, lab, m)) == pytest.approx(0.5 * 0.18 + 0.5 * 0.08, abs=1e-6)
        # scaling every weight alike changes nothing: only their ratios count
        assert float(weighted_mse(q, lab, 3 * m)) == pytest.approx(float(weighted_mse(q, lab, m)))

    def test_pixels_marked_minus_one_are_left_out(self):
        q = torch.tensor([[[[0.5, 0.2, 0.0, 0.4]]]])
        lab = torch.tensor([[[[1.0, 0.0, 0.0, 0.0]]]])
        m = torch.tensor([[[[1.0, 0.0, -1.0, -1.0]]]])
        # object .25; background .04 on one pixel, over the three non-object pixels as in the
        # paper's loss (the two left out add no error)
        assert float(weighted_mse(q, lab, m)) == pytest.approx(0.5 * 0.25 + 0.5 * 0.04 / 3,
                                                                abs=1e-6)
        q2 = q.clone()
        q2[..., 2:] = torch.tensor([0.9, 0.1])
        assert float(weighted_mse(q2, lab, m)) == pytest.approx(float(weighted_mse(q, lab, m)))

    def test_peak_weight_counts_high_labels_more(self):
        # object pixels L = [1, 0.5], E^2 = [.25, .04]; peak weight 2 -> weights 3 : 2
        q = torch.tensor([[[[0.5, 0.3, 0.0, 0.4]]]])
        lab = torch.tensor([[[[1.0, 0.5, 0.0, 0.0]]]])
        m = torch.tensor([[[[1.0, 1.0, 0.0, 0.0]]]])
        obj = (3 * 0.25 + 2 * 0.04) / 5
        assert float(weighted_mse(q, lab, m, peak_weight=2.0)) == pytest.approx(
            0.5 * obj + 0.5 * 0.16 / 2, abs=1e-6)
        # 0 is the paper's loss; the background is never re-weighted
        assert float(weighted_mse(q, lab, m, peak_weight=0.0)) == pytest.approx(
            0.5 * (0.25 + 0.04) / 2 + 0.5 * 0.08, abs=1e-6)

    def test_shape_mismatch(self):
        with pytest.raises(StudioError, match="shape"):
            weighted_mse(torch.zeros(1, 1, 2, 2), torch.zeros(1, 1, 2, 3), torch.zeros(1, 1, 2, 2))


def _samples(n: int, seed: int = 0) -> list:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        x0, y0 = int(rng.integers(5, 50)), int(rng.integers(5, 25))
        w, h = int(rng.integers(20, 40)), int(rng.integers(15, 30))
        sc = boxes_scene(w=96, h=64, boxes=((x0, y0, x0 + w, y0 + h, 0.9 - 0.05 * rng.random()),), seed=i)
        s = make_sample(sc)
        s.name = f"box{i}"
        out.append(s)
    return out


class TestSteps:
    @pytest.mark.slow
    def test_one_step_lowers_loss_on_the_batch(self):
        torch.manual_seed(0)
        ds = QualityDataset(_samples(4), (64, 96), augment=False)
        x, lab, m = (torch.stack(t) for t in zip(*[ds[i] for i in range(4)]))
        model = QualityUNet(TINY)
        opt = torch.optim.SGD(model.parameters(), lr=0.05, momentum=0.0)
        model.train()
        before = weighted_mse(model(x), lab, m)
        opt.zero_grad()
        before.backward()
        opt.step()
        with torch.no_grad():  # still train mode: batch statistics of the same batch
            after = weighted_mse(model(x), lab, m)
        assert after.item() < before.item()

    @pytest.mark.slow
    def test_few_steps_lower_loss_and_files_written(self, tmp_path):
        samples = _samples(6)  # 4 train, 2 val
        cfg = TrainConfig(out_dir=str(tmp_path / "run"), epochs=4, batch_size=2, optimizer="adamw",
                          lr=3e-3, crop_hw=(64, 96), model=TINY, progress=False, gray_dropout=0.0)
        res = train_on_samples(samples[:4], samples[4:], cfg)
        hist = res["history"]
        assert len(hist) == 4 and res["steps"] == 8
        assert hist[-1]["train_loss"] < hist[0]["train_loss"]
        assert hist[-1]["val_loss"] < hist[0]["val_loss"]
        run = tmp_path / "run"
        for f in ("model_best.pt", "model_last.pt", "train_state.pt", "log.jsonl"):
            assert (run / f).is_file(), f
        lines = [json.loads(s) for s in (run / "log.jsonl").read_text().splitlines()]
        assert [r["epoch"] for r in lines] == [1, 2, 3, 4]
        assert all(np.isfinite(r["val_loss"]) for r in lines)
        net = NetworkQuality.load(run / "model_best.pt")
        assert net.meta["training"]["n_train"] == 4 and net.meta["epoch"] >= 1
        assert net.train_px_per_mm == pytest.approx(0.4, rel=0.01)

    @pytest.mark.slow
    def test_resume_continues_where_it_stopped(self, tmp_path):
        samples = _samples(4)
        common = dict(out_dir=str(tmp_path / "run"), epochs=2, batch_size=2, lr=1e-3,
                      optimizer="adamw", crop_hw=(64, 96), model=TINY, progress=False)
        full = train_on_samples(samples[:2], samples[2:],
                                TrainConfig(**{**common, "out_dir": str(tmp_path / "full")}))
        part = train_on_samples(samples[:2], samples[2:], TrainConfig(**common, max_steps=1))
        assert part["steps"] == 1
        rest = train_on_samples(samples[:2], samples[2:], TrainConfig(**common))
        assert rest["steps"] == 2
        # Same data order, augmentation and schedule: resumed weights equal the uninterrupted run.
        for (k, a), b in zip(full["model"].state_dict().items(), rest["model"].state_dict().values()):
            if a.is_floating_point():
                torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5, msg=k)

    @pytest.mark.slow
    def test_per_image_norms_train_and_the_checkpoint_asks_for_them(self, tmp_path):
        """--norm image: the loss falls, the checkpoint records it, and inference loads the
        per-image norms without being asked (the same normalisation as in training)."""
        from studio.quality.unet import ImageBatchNorm2d

        samples = _samples(6)
        cfg = TrainConfig(out_dir=str(tmp_path / "run"), epochs=3, batch_size=2, optimizer="adamw",
                          lr=3e-3, crop_hw=(64, 96), model=TINY, progress=False, gray_dropout=0.0,
                          norm="image")
        res = train_on_samples(samples[:4], samples[4:], cfg)
        assert res["history"][-1]["train_loss"] < res["history"][0]["train_loss"]
        # fp32: on a CPU with bf16 (AMX, AVX512-BF16) "auto" would run in bf16 (0.004 apart)
        net = NetworkQuality.load(tmp_path / "run" / "model_last.pt", InferenceParams(precision="fp32"))
        assert net.meta["norm"] == "image"
        assert sum(isinstance(m, ImageBatchNorm2d) for m in net.model.modules()) == 46
        x = samples[4].image.astype(np.float32)[:, :64, :96]
        with torch.no_grad():  # the trained model and the loaded one (fp16 weights) agree
            q_train = res["model"].eval()(torch.from_numpy(np.ascontiguousarray(x))[None])[0, 0]
        np.testing.assert_allclose(net.predict_image(x), q_train.numpy(), atol=2e-3)

    def test_bad_batch_and_settings(self, tmp_path):
        samples = _samples(3)
        with pytest.raises(StudioError, match="fewer training scenes than one batch"):
            train_on_samples(samples[:2], samples[2:], TrainConfig(
                out_dir=str(tmp_path), batch_size=4, crop_hw=(64, 96), model=TINY, progress=False))
        with pytest.raises(StudioError, match="optimizer"):
            TrainConfig(optimizer="rmsprop").validate()
        with pytest.raises(StudioError, match="norm"):
            TrainConfig(norm="group").validate()


def test_split_is_disjoint_seeded_and_complete():
    paths = [Path(f"s{i:03d}") for i in range(20)]
    tr, va = split_scenes(paths, 0.2, seed=3)
    assert len(va) == 4 and len(tr) == 16 and not set(tr) & set(va)
    assert sorted(tr + va) == sorted(paths)
    assert split_scenes(paths, 0.2, seed=3) == (tr, va)
    assert split_scenes(paths, 0.2, seed=4)[1] != va
