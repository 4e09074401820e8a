"""The int8 quality network: quantisation, its calibration record, and Q against fp32."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from studio.errors import StudioError
from studio.quality.int8 import (Int8UNet, calibrate, default_calibration, load_calibration,
                                 quantize_model, save_calibration)
from studio.quality.network import (PRECISION_ENV, InferenceParams, NetworkQuality,
                                    _checked_checkpoint, calibration_path, default_checkpoint,
                                    inference_precision, save_checkpoint)
from studio.quality.int8 import _row_absmax
from studio.quality.unet import QualityUNet, adapt_batch_norms, fuse_batch_norms

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif("x86" not in torch.backends.quantized.supported_engines,
                                reason="torch without its x86 int8 kernels")


def _images(n: int = 3, h: int = 64, w: int = 96) -> list[torch.Tensor]:
    """Smooth random inputs in [-1, 1], the range of the network's channels."""
    g = torch.Generator().manual_seed(0)
    low = torch.rand(n, 3, h // 8, w // 8, generator=g) * 2 - 1
    return [torch.nn.functional.interpolate(low[i:i + 1], size=(h, w), mode="bilinear")
            for i in range(n)]


@pytest.fixture(scope="module")
def fused() -> QualityUNet:
    """A random-weight U-Net with batch norms given statistics, folded."""
    torch.manual_seed(0)
    m = QualityUNet().eval()
    for mod in m.modules():
        if isinstance(mod, torch.nn.BatchNorm2d):
            mod.running_var.uniform_(0.5, 2.0)
            mod.running_mean.uniform_(-0.1, 0.1)
    return fuse_batch_norms(m)


def test_int8_follows_fp32_on_the_calibrated_inputs(fused):
    """Every quantised point is calibrated, and Q of the int8 model follows fp32's."""
    imgs = _images()
    rec = calibrate(fused, imgs, "0" * 64, "random")
    assert rec["images"] == 3 and rec["quant_range"] == [0, 127]
    assert {"input", "conv1", "layer1.0.out", "layer2.0.down", "decoder.3.cat",
            "decoder.4.conv2"} <= set(rec["points"])
    assert "decoder.4.cat" not in rec["points"]  # the last stage has no skip
    q8 = quantize_model(fused, rec)
    assert isinstance(q8, Int8UNet) and q8.head.weight.dtype == torch.float32
    with torch.no_grad():
        for x in imgs:
            a, b = fused(x), q8(x)
            assert a.shape == b.shape == (1, 1, 64, 96)
            assert float((a - b).abs().max()) < 0.05
    with pytest.raises(StudioError, match="multiples of 32"):
        q8(torch.zeros(1, 3, 40, 64))


def test_calibration_record_is_checked(fused, tmp_path):
    rec = calibrate(fused, _images(1), "ab" * 32, "random")
    p = save_calibration(rec, tmp_path / "cal.json")
    assert load_calibration(p, "ab" * 32)["points"] == json.loads(p.read_text())["points"]
    with pytest.raises(StudioError, match="another checkpoint"):
        load_calibration(p, "cd" * 32)
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(StudioError, match="not a studio int8 calibration"):
        load_calibration(tmp_path / "bad.json")
    with pytest.raises(StudioError, match="lacks points"):
        Int8UNet(fused, {k: v for k, v in rec["points"].items() if k != "layer3.2.out"})
    with pytest.raises(StudioError, match="fold into the convolutions"):
        Int8UNet(adapt_batch_norms(QualityUNet().eval()), rec["points"])
    with pytest.raises(StudioError, match="eval mode"):
        Int8UNet(QualityUNet().train(), rec["points"])
    with pytest.raises(StudioError, match="no calibration images"):
        calibrate(fused, [], "0" * 64, "none")


def test_precision_auto_is_int8_only_where_calibrated(fused, tmp_path, monkeypatch):
    """auto: bf16 where native, else int8 with a calibration beside the checkpoint, else fp32;
    the environment overrides auto; an explicit int8 without a calibration is refused."""
    from studio.quality.precision import cpu_has_bf16

    monkeypatch.delenv(PRECISION_ENV, raising=False)
    cpu = torch.device("cpu")
    ckpt = save_checkpoint(tmp_path / "net.pt", QualityUNet(), {"train_px_per_mm": 0.5})
    assert calibration_path(ckpt) == tmp_path / "net_int8.json"
    plain = "bf16" if cpu_has_bf16() else "fp32"
    assert inference_precision("auto", cpu, ckpt) == plain
    with pytest.raises(StudioError, match="no int8 calibration"):
        NetworkQuality.load(ckpt, InferenceParams(precision="int8"), device="cpu")
    digest = _checked_checkpoint(ckpt)[2]
    model = fuse_batch_norms(NetworkQuality.load(ckpt, InferenceParams(precision="fp32")).model)
    save_calibration(calibrate(model, _images(1), digest, "random"), calibration_path(ckpt))
    assert inference_precision("auto", cpu, ckpt) == ("bf16" if cpu_has_bf16() else "int8")
    net = NetworkQuality.load(ckpt, InferenceParams(precision="int8"), device="cpu")
    assert net.precision == "int8" and isinstance(net.model, Int8UNet)
    q = net.predict_image(np.zeros((3, 50, 70), np.float32))
    assert q.shape == (50, 70) and q.dtype == np.float32
    assert inference_precision("fp32", cpu, ckpt) == "fp32"
    monkeypatch.setenv(PRECISION_ENV, "fp32")
    assert inference_precision("auto", cpu, ckpt) == "fp32"
    assert inference_precision("int8", cpu, ckpt) == "int8"
    monkeypatch.setenv(PRECISION_ENV, "int8")
    assert inference_precision("auto", cpu, None) == "fp32"  # no calibration to use
    adapted = NetworkQuality.load(ckpt, InferenceParams(adapt_norm=True), device="cpu")
    assert adapted.precision == "fp32"
    with pytest.raises(StudioError, match="folded batch norms only"):
        NetworkQuality.load(ckpt, InferenceParams(precision="int8", adapt_norm=True), device="cpu")
    monkeypatch.setenv(PRECISION_ENV, "fp8")
    with pytest.raises(StudioError, match="precision"):
        inference_precision("auto", cpu, ckpt)
    with pytest.raises(StudioError, match="precision"):
        InferenceParams(precision="fp16").validate()


#: The bound int8 keeps to fp32 on the network's own inputs (the sample scenes, 512x320).
MEAN_BOUND, P99_BOUND, MAX_BOUND, AGREE_BOUND = 0.005, 0.02, 0.1, 0.995


@pytest.mark.slow
def test_shipped_int8_stays_within_its_bound_of_fp32_on_the_sample_scenes():
    """The shipped calibration fits the shipped checkpoint, and on each sample scene int8's Q
    differs from fp32's by at most 0.005 on average, 0.02 at the 99th percentile and 0.1
    anywhere, and both put a pixel on the same side of Q = 0.5 for at least 99.5 % of pixels
    (measured: at most 0.0005, 0.007, 0.027 and 99.93 %)."""
    from studio.pipeline import DetectParams, prepare
    from studio.quality import QualityInputs
    from studio.scene_io import find_scenes, load_scene

    assert default_calibration() == calibration_path(default_checkpoint())
    fp32 = NetworkQuality.load(default_checkpoint(), InferenceParams(precision="fp32"))
    int8 = NetworkQuality.load(default_checkpoint(), InferenceParams(precision="int8"))
    assert (fp32.precision, int8.precision) == ("fp32", "int8")
    for path in find_scenes([str(REPO / "sample_scenes")]):
        pr = prepare(load_scene(path), DetectParams(quality="analytic"))
        inp = QualityInputs(pr.scene, pr.prep, pr.geometry, pr.workspace_mask,
                            pr.workspace.plane)
        a, b = fp32.predict(inp), int8.predict(inp)
        d = np.abs(a - b)
        assert d.mean() <= MEAN_BOUND and np.quantile(d, 0.99) <= P99_BOUND, path.name
        assert d.max() <= MAX_BOUND, path.name
        assert ((a >= 0.5) == (b >= 0.5)).mean() >= AGREE_BOUND, path.name


def test_point_names_are_those_the_calibration_observes(fused):
    from studio.quality.int8 import _point_names

    rec = calibrate(fused, _images(1), "0" * 64, "random")
    assert _point_names(fused) == list(rec["points"]) and len(rec["points"]) == 67


def _int8_state(model: Int8UNet) -> dict[str, torch.Tensor]:
    """Every int8 weight, its scales and the bias of each convolution, and the head."""
    out = {}
    for name, m in model.named_modules():
        if hasattr(m, "packed"):
            w, b = torch.ops.quantized.conv2d_unpack(m.packed)
            out[name + ".w"], out[name + ".s"], out[name + ".b"] = (
                w.int_repr(), w.q_per_channel_scales(), b)
    out["head.w"], out["head.b"] = model.head.weight.detach(), model.head.bias.detach()
    return out


def _stats_model(seed: int = 1) -> QualityUNet:
    """A random U-Net in eval mode whose batch norms have non-trivial statistics."""
    torch.manual_seed(seed)
    m = QualityUNet().eval()
    for mod in m.modules():
        if isinstance(mod, torch.nn.BatchNorm2d):
            mod.running_var.uniform_(0.5, 2.0)
            mod.running_mean.uniform_(-0.1, 0.1)
            mod.weight.data.uniform_(0.5, 1.5)
            mod.bias.data.uniform_(-0.1, 0.1)
    return m


def test_folding_layer_by_layer_gives_the_int8_weights_of_the_folded_model(tmp_path):
    """The int8 load folds each batch norm as it quantises, from the checkpoint's float16
    weights: the same int8 weights, scales, biases and Q, bit for bit, as quantising the
    float32 model folded by fuse_batch_norms (as before); the fp32 load is unchanged."""
    ckpt = save_checkpoint(tmp_path / "net.pt", _stats_model(), {"train_px_per_mm": 0.5})
    digest = _checked_checkpoint(ckpt)[2]
    fp32 = NetworkQuality.load(ckpt, InferenceParams(precision="fp32"), device="cpu").model
    rec = calibrate(fp32, _images(1), digest, "random")
    save_calibration(rec, calibration_path(ckpt))
    folded = _int8_state(quantize_model(fp32, rec))
    net = NetworkQuality.load(ckpt, InferenceParams(precision="int8"), device="cpu")
    direct = _int8_state(net.model)
    assert folded.keys() == direct.keys()
    for k in folded:
        assert folded[k].dtype == direct[k].dtype and torch.equal(folded[k], direct[k]), k
    x = _images(1)[0]
    with torch.no_grad():
        assert torch.equal(quantize_model(fp32, rec)(x), net.model(x))


def test_row_absmax_is_the_inf_norm_of_each_output_channel():
    torch.manual_seed(0)
    for w in (torch.randn(8, 5, 3, 3), torch.randn(8, 5, 3, 3).contiguous(
            memory_format=torch.channels_last), torch.randn(4, 6, 1, 1),
              torch.randn(8, 5, 3, 3).transpose(2, 3)):
        assert torch.equal(_row_absmax(w), torch.linalg.vector_norm(w, float("inf"),
                                                                    dim=(1, 2, 3)))
