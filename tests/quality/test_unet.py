"""The U-Net / ResNet-34 model: shapes, output range, torchvision names, gradients."""

from __future__ import annotations

import copy

import pytest
import torch

from studio.errors import StudioError
from studio.quality.unet import QualityUNet, UNetConfig, load_encoder_weights

# torchvision's resnet34: BasicBlock x [3, 4, 6, 3]; first block of layers 2-4 has a downsample.
_BN = ("weight", "bias", "running_mean", "running_var", "num_batches_tracked")


def _torchvision_resnet34_names() -> list[str]:
    """The state-dict keys of torchvision.models.resnet34(), without fc.*, written out by rule."""
    names = ["conv1.weight"] + [f"bn1.{b}" for b in _BN]
    for layer, blocks in zip((1, 2, 3, 4), (3, 4, 6, 3)):
        for i in range(blocks):
            p = f"layer{layer}.{i}"
            names += [f"{p}.conv1.weight"] + [f"{p}.bn1.{b}" for b in _BN]
            names += [f"{p}.conv2.weight"] + [f"{p}.bn2.{b}" for b in _BN]
            if i == 0 and layer > 1:
                names += [f"{p}.downsample.0.weight"] + [f"{p}.downsample.1.{b}" for b in _BN]
    return names


@pytest.fixture(scope="module")
def model() -> QualityUNet:
    torch.manual_seed(0)
    return QualityUNet()


class TestEncoderNames:
    def test_names_equal_torchvision(self, model):
        got = list(model.encoder.state_dict().keys())
        assert sorted(got) == sorted(_torchvision_resnet34_names())
        assert len(got) == 216

    def test_literal_names_and_shapes(self, model):
        sd = model.encoder.state_dict()
        assert sd["conv1.weight"].shape == (64, 3, 7, 7)
        assert sd["layer3.5.conv2.weight"].shape == (256, 256, 3, 3)
        assert sd["layer4.2.bn2.running_var"].shape == (512,)
        assert sd["layer2.0.downsample.0.weight"].shape == (128, 64, 1, 1)
        assert "layer3.6.conv1.weight" not in sd and "layer1.0.downsample.0.weight" not in sd

    def test_counts_per_layer(self, model):
        keys = model.encoder.state_dict().keys()
        counts = {f"layer{i}": sum(k.startswith(f"layer{i}.") for k in keys) for i in range(1, 5)}
        # 12 keys per plain block, 18 with a downsample.
        assert counts == {"layer1": 36, "layer2": 54, "layer3": 78, "layer4": 42}

    def test_parameter_count_is_resnet34_without_fc(self, model):
        # torchvision resnet34 has 21,797,672 parameters, fc 512 * 1000 + 1000 of them.
        n = sum(p.numel() for p in model.encoder.parameters())
        assert n == 21_797_672 - 513_000

    def test_load_torchvision_style_state_dict(self):
        torch.manual_seed(1)
        src = QualityUNet().encoder.state_dict()
        tv = {k: v.clone() for k, v in src.items()}
        tv["fc.weight"], tv["fc.bias"] = torch.zeros(1000, 512), torch.zeros(1000)
        dst = QualityUNet()
        ignored = load_encoder_weights(dst, tv)
        assert ignored == ["fc.weight", "fc.bias"]
        for k, v in dst.encoder.state_dict().items():
            assert torch.equal(v, src[k]), k

    def test_load_refuses_foreign_state_dict(self):
        dst = QualityUNet()
        bad = dict(dst.encoder.state_dict())
        bad["layer5.0.conv1.weight"] = torch.zeros(1)
        with pytest.raises(StudioError, match="not a ResNet-34"):
            load_encoder_weights(dst, bad)
        bad = dict(dst.encoder.state_dict())
        bad["conv1.weight"] = torch.zeros(64, 4, 7, 7)
        with pytest.raises(StudioError, match=r"wrong shape.*\(64, 3, 7, 7\)"):
            load_encoder_weights(dst, bad)


class TestForward:
    def test_shape_and_range(self, model):
        model.eval()
        x = torch.randn(2, 3, 64, 96) * 3
        with torch.no_grad():
            q = model(x)
        assert q.shape == (2, 1, 64, 96)
        assert float(q.min()) >= 0.0 and float(q.max()) <= 1.0

    def test_rejects_bad_shapes(self, model):
        with pytest.raises(StudioError, match="multiples of 32"):
            model(torch.zeros(1, 3, 50, 64))
        with pytest.raises(StudioError, match=r"expected \(B, 3, H, W\)"):
            model(torch.zeros(1, 4, 64, 64))

    def test_skip_connections_carry_fine_detail(self, model):
        # A one-pixel change must change the output near that pixel (full-resolution path).
        model.eval()
        x = torch.zeros(1, 3, 64, 64)
        y = x.clone()
        y[0, :, 33, 33] = 5.0
        with torch.no_grad():
            d = (model(x) - model(y)).abs()[0, 0]
        assert float(d[31:36, 31:36].max()) > 0

    @pytest.mark.slow
    def test_gradient_reaches_every_stage(self):
        torch.manual_seed(0)
        m = QualityUNet(UNetConfig(decoder_channels=(32, 16, 16, 8, 8)))
        m.train()
        x = torch.randn(2, 3, 64, 64)
        m(x).mean().backward()
        for name in ("encoder.conv1.weight", "encoder.layer4.0.conv1.weight",
                     "decoder.0.conv1.0.weight", "decoder.4.conv2.0.weight", "head.weight"):
            g = dict(m.named_parameters())[name].grad
            assert g is not None and float(g.abs().sum()) > 0, name


class TestImageBatchNorm:
    """Prediction-time batch norm: the input's own statistics, mixed with the training ones."""

    def _bn(self) -> torch.nn.BatchNorm2d:
        torch.manual_seed(3)
        bn = torch.nn.BatchNorm2d(4)
        with torch.no_grad():
            bn.weight.uniform_(0.5, 2.0)
            bn.bias.uniform_(-1.0, 1.0)
            bn.running_mean.uniform_(-2.0, 2.0)
            bn.running_var.uniform_(0.5, 3.0)
        return bn.eval()

    def test_prior_zero_is_each_images_statistics_and_a_large_prior_the_training_ones(self):
        from studio.quality.unet import adapt_batch_norms

        bn = self._bn()
        x = torch.randn(2, 4, 16, 24) * 3 + 5  # far from the running statistics
        x[1] = x[1] * 0.5 - 4  # the second image differs from the first
        with torch.no_grad():
            frozen = bn(x)
            bn.train()  # training mode, one image at a time: normalised by that image
            batch = torch.cat([bn(x[i:i + 1].clone()) for i in range(2)])
            bn.load_state_dict(self._bn().state_dict())  # the running stats it just moved
            bn.eval()
        own = adapt_batch_norms(torch.nn.Sequential(copy.deepcopy(bn)), prior=0.0)
        trained = adapt_batch_norms(torch.nn.Sequential(copy.deepcopy(bn)), prior=1e9)
        with torch.no_grad():
            torch.testing.assert_close(own(x), batch, rtol=1e-4, atol=1e-4)
            # one image alone (the inference path) is normalised as within a batch
            torch.testing.assert_close(own(x[1:]), own(x)[1:], rtol=1e-5, atol=1e-5)
            torch.testing.assert_close(trained(x), frozen, rtol=1e-4, atol=1e-4)
            assert float((own(x) - frozen).abs().max()) > 1.0

    def test_keys_and_parameters_stay_and_bad_priors_are_refused(self):
        from studio.quality.unet import ImageBatchNorm2d, adapt_batch_norms

        torch.manual_seed(1)
        model = QualityUNet(UNetConfig(decoder_channels=(32, 16, 16, 8, 8)))
        before = {k: v.clone() for k, v in model.state_dict().items()}
        adapt_batch_norms(model, prior=2.0)
        after = model.state_dict()
        assert before.keys() == after.keys()
        assert all(torch.equal(before[k], after[k]) for k in before)
        norms = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)]
        assert len(norms) == 46 and all(isinstance(m, ImageBatchNorm2d) and m.prior == 2.0
                                        for m in norms)
        for bad in (-1.0, float("nan"), float("inf")):
            with pytest.raises(StudioError, match="prior"):
                adapt_batch_norms(model, prior=bad)
