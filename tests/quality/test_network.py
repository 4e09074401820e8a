"""Checkpoints (round trip, refusal of foreign/tampered files) and network inference on scenes."""

from __future__ import annotations

import dataclasses
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from studio.errors import StudioError
from studio.geometry import compute_geometry
from studio.preprocessing import preprocess_depth
from studio.quality import QualityInputs, get_quality_source
from studio.quality.network import (CHECKPOINT_FORMAT, InferenceParams, NetworkQuality,
                                    bench_inference, default_checkpoint, load_checkpoint,
                                    model_from_checkpoint, save_checkpoint)
from studio.quality.unet import QualityUNet, UNetConfig, fuse_batch_norms

from .conftest import boxes_scene

TINY = UNetConfig(decoder_channels=(32, 16, 16, 8, 8))


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory) -> Path:
    """A checkpoint of a randomly initialised tiny-decoder model with non-trivial BN stats."""
    torch.manual_seed(0)
    m = QualityUNet(TINY)
    m.train()
    with torch.no_grad():
        m(torch.randn(2, 3, 64, 64) * 2 + 0.5)  # move the running statistics off their defaults
    path = tmp_path_factory.mktemp("ck") / "model.pt"
    save_checkpoint(path, m, {"train_px_per_mm": 0.4, "training": {"notes": "test"}})
    return path


def _inputs(scene):
    prep = preprocess_depth(scene.depth_m)
    return QualityInputs(scene, prep, compute_geometry(prep.depth_m, scene.intrinsics,
                                                       prep.working_depth_m))


class TestRoundTrip:
    @pytest.mark.slow
    def test_weights_only_load_and_same_outputs(self, ckpt):
        raw = torch.load(ckpt, weights_only=True)
        assert raw["format"] == CHECKPOINT_FORMAT and raw["version"] == 1
        assert raw["state"]["encoder.conv1.weight"].dtype == torch.float16
        net, _ = model_from_checkpoint(ckpt)
        # The same fp16 weights in a fresh float32 model give identical outputs.
        state, meta = load_checkpoint(ckpt)
        m2 = QualityUNet(UNetConfig.from_dict(meta["model"]))
        m2.load_state_dict({k: v.to(m2.state_dict()[k].dtype) for k, v in state.items()})
        m2.eval()
        x = torch.randn(1, 3, 64, 96)
        with torch.no_grad():
            torch.testing.assert_close(net(x), m2(x))
        assert meta["train_px_per_mm"] == 0.4 and meta["model"]["decoder_channels"] == [32, 16, 16, 8, 8]

    def test_loading_skips_random_init_only_for_itself(self, ckpt):
        """The load does not initialise weights it overwrites; models built afterwards are
        initialised as before (the patched torch.nn.init is restored)."""
        model, _ = model_from_checkpoint(ckpt)
        state, _ = load_checkpoint(ckpt)
        own = model.state_dict()
        for k, v in state.items():
            assert torch.equal(own[k], v.to(own[k].dtype)), k
        torch.manual_seed(1)
        a = QualityUNet(TINY).encoder.conv1.weight
        torch.manual_seed(2)
        b = QualityUNet(TINY).encoder.conv1.weight
        assert a.std() > 0.01 and not torch.equal(a, b)

    def test_loaded_network_has_its_batch_norms_folded_with_the_same_outputs(self, ckpt):
        """Loading for inference folds all 46 batch norms into their convolutions; the outputs
        match the unfused model's (non-trivial running statistics) to float32 rounding."""
        model, _ = model_from_checkpoint(ckpt)
        n_bn = sum(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules())
        net = NetworkQuality.load(ckpt, device="cpu", params=InferenceParams(precision="fp32"))
        assert n_bn == 46
        assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in net.model.modules())
        x = torch.randn(2, 3, 64, 96)
        with torch.no_grad():
            torch.testing.assert_close(net.model(x), model(x), rtol=1e-5, atol=1e-6)

    def test_folding_refuses_a_model_in_training_mode(self):
        with pytest.raises(StudioError, match="eval mode"):
            fuse_batch_norms(QualityUNet(TINY).train())

    @pytest.mark.slow
    def test_fp16_storage_close_to_fp32_model(self, tmp_path):
        torch.manual_seed(2)
        m = QualityUNet(TINY).eval()
        p = save_checkpoint(tmp_path / "a.pt", m, {})
        fp32 = InferenceParams(precision="fp32")
        net = NetworkQuality.load(p, device="cpu", params=fp32)
        x = torch.randn(1, 3, 64, 64)
        with torch.no_grad():
            assert float((net.model(x) - m(x)).abs().max()) < 5e-3
        p32 = save_checkpoint(tmp_path / "b.pt", m, {}, dtype=torch.float32)
        with torch.no_grad():  # the same outputs, to the rounding of the folded batch norms
            torch.testing.assert_close(NetworkQuality.load(p32, device="cpu", params=fp32).model(x),
                                       m(x), rtol=1e-4, atol=1e-4)

    @pytest.mark.slow
    def test_predict_on_scene_shape_range_and_holes(self, ckpt):
        depth = boxes_scene().depth_m.copy()
        depth[10:30, 100:130] = 0  # a large hole on the floor
        sc = boxes_scene()
        sc.depth_m = depth
        net = NetworkQuality.load(ckpt, device="cpu")
        q = net.predict(_inputs(sc))
        assert q.shape == sc.shape and q.dtype == np.float32
        assert q.min() >= 0 and q.max() <= 1
        assert np.all(q[12:28, 102:128] == 0)
        assert q[60, 60] > 0  # a random model is not all zero elsewhere
        # Depth-only scenes work too.
        q2 = net.predict(_inputs(boxes_scene(color=False)))
        assert q2.shape == sc.shape

    @pytest.mark.slow
    def test_empty_bin_gate_zeroes_q_off_the_objects(self, ckpt):
        sc = boxes_scene()  # box top rows 40:80, cols 30:90 at 0.9 m on a 1 m floor
        gated = NetworkQuality.load(ckpt, device="cpu").predict(_inputs(sc))
        raw = NetworkQuality.load(ckpt, device="cpu",
                                  params=InferenceParams(background_gate=False)).predict(_inputs(sc))
        floor = np.ones(sc.shape, bool)
        floor[35:85, 25:95] = False
        assert raw[floor].max() > 0 and np.all(gated[floor] == 0)
        np.testing.assert_array_equal(gated[45:75, 35:85], raw[45:75, 35:85])
        # Without an empty-bin image there is nothing to gate with: the network's Q as it is.
        sc.background_depth_m = None
        np.testing.assert_array_equal(
            NetworkQuality.load(ckpt, device="cpu").predict(_inputs(sc)), raw)

    def test_working_scale_follows_training_scale(self, ckpt):
        net = NetworkQuality.load(ckpt, device="cpu")
        assert net.working_scale((480, 640), 0.8) == pytest.approx(0.5)
        assert net.working_scale((800, 1280), 0.4) == pytest.approx(1.0)
        assert net.working_scale((800, 1280), 0.1) == pytest.approx(1.0)  # max_side bound
        assert net.working_scale((200, 320), 0.1) == pytest.approx(2.0)  # max_upscale
        net.params = InferenceParams(match_scale=False)
        assert net.working_scale((480, 640), 0.8) == pytest.approx(1.0)
        # a coarser working image: the resolution scales the factor, within the same bounds
        net.params = InferenceParams(resolution=0.7)
        assert net.working_scale((480, 640), 0.8) == pytest.approx(0.35)
        assert net.working_scale((200, 320), 0.1) == pytest.approx(2.0)  # still max_upscale
        assert net.working_scale((480, 640), 4.0) == pytest.approx(128 / 480)  # min_side bound
        net.params = InferenceParams(resolution=0.7, match_scale=False)
        assert net.working_scale((480, 640), 0.8) == pytest.approx(0.7)
        with pytest.raises(StudioError, match="resolution"):
            InferenceParams(resolution=1.5).validate()

    def test_quality_registry_loads_network(self, ckpt):
        src, msg = get_quality_source("network", ckpt)
        assert src.name == "network" and "network" in msg
        src, msg = get_quality_source("auto", ckpt.parent / "missing.pt")
        assert src.name == "analytic" and "no network checkpoint" in msg

    def test_default_checkpoint_is_package_data(self):
        p = default_checkpoint()
        assert p.name == "quality_unet.pt" and p.parent.name == "data"
        assert p.parent.parent.name == "studio"
        assert p.stat().st_size <= 50 * 2**20, "the shipped checkpoint must stay <= 50 MB"
        net = NetworkQuality.load(p, device="cpu")  # shipped, and passes every check
        assert net.train_px_per_mm and net.meta["training"]["n_train"] >= 100


class TestRefusal:
    def _expect(self, path: Path, pattern: str) -> None:
        with pytest.raises(StudioError) as err:
            NetworkQuality.load(path)
        assert str(path) in str(err.value)
        assert pattern in str(err.value)

    def test_random_bytes(self, tmp_path):
        p = tmp_path / "random.pt"
        p.write_bytes(np.random.default_rng(0).bytes(4096))
        self._expect(p, "not")

    def test_truncated(self, ckpt, tmp_path):
        data = ckpt.read_bytes()
        for frac in (0.5, 0.99):
            p = tmp_path / f"trunc{frac}.pt"
            p.write_bytes(data[: int(len(data) * frac)])
            self._expect(p, "not a readable checkpoint")

    def test_empty_and_missing(self, tmp_path):
        p = tmp_path / "empty.pt"
        p.write_bytes(b"")
        self._expect(p, "empty")
        self._expect(tmp_path / "none.pt", "not found")

    def test_foreign_pickle_is_not_executed(self, tmp_path):
        marker = tmp_path / "pwned"

        class Evil:
            def __reduce__(self):
                return (Path.touch, (marker,))

        p = tmp_path / "evil.pt"
        p.write_bytes(pickle.dumps({"format": CHECKPOINT_FORMAT, "x": Evil()}))
        self._expect(p, "refused")
        torch.save({"format": CHECKPOINT_FORMAT, "x": Evil()}, tmp_path / "evil2.pt")
        marker.unlink(missing_ok=True)
        self._expect(tmp_path / "evil2.pt", "refused")
        assert not marker.exists()

    def test_plain_torch_file_of_another_kind(self, tmp_path):
        p = tmp_path / "sd.pt"
        torch.save(QualityUNet(TINY).state_dict(), p)
        self._expect(p, "not a studio quality-network checkpoint")

    def test_wrong_version(self, ckpt, tmp_path):
        raw = torch.load(ckpt, weights_only=True)
        raw["version"] = 99
        p = tmp_path / "v99.pt"
        torch.save(raw, p)
        self._expect(p, "unsupported checkpoint version")

    def test_other_input_encoding(self, tmp_path):
        # A valid, untampered checkpoint whose network expects another input encoding.
        p = save_checkpoint(tmp_path / "v1in.pt", QualityUNet(TINY), {"input_version": 1})
        self._expect(p, "another input encoding")

    def test_tampered_weight(self, ckpt, tmp_path):
        raw = torch.load(ckpt, weights_only=True)
        raw["state"]["head.weight"][0, 0, 0, 0] += 1.0
        p = tmp_path / "tampered.pt"
        torch.save(raw, p)
        self._expect(p, "do not match their SHA-256")

    def test_tampered_metadata(self, ckpt, tmp_path):
        raw = torch.load(ckpt, weights_only=True)
        raw["meta"]["train_px_per_mm"] = 3.0
        p = tmp_path / "meta.pt"
        torch.save(raw, p)
        self._expect(p, "do not match their SHA-256")

    def test_flipped_byte_inside_the_archive(self, ckpt, tmp_path):
        # Change one byte of a weight's storage inside the zip (a damaged download).
        src = zipfile.ZipFile(ckpt)
        names = [n for n in src.namelist() if "/data/" in n]
        big = max(names, key=lambda n: src.getinfo(n).file_size)
        p = tmp_path / "flipped.pt"
        with zipfile.ZipFile(p, "w", zipfile.ZIP_STORED) as dst:
            for n in src.namelist():
                b = bytearray(src.read(n))
                if n == big:
                    b[len(b) // 2] ^= 0xFF
                dst.writestr(src.getinfo(n), bytes(b))
        with pytest.raises(StudioError) as err:
            NetworkQuality.load(p)
        assert str(p) in str(err.value)

    def test_network_source_without_checkpoint_raises(self, tmp_path):
        with pytest.raises(StudioError, match="no network checkpoint"):
            get_quality_source("network", tmp_path / "missing.pt")


@pytest.mark.slow
def test_bench_inference_reports_each_size(ckpt):
    said = []
    res = bench_inference(sizes=((64, 48), (96, 64)), repeats=2, checkpoint=ckpt, log=said.append)
    assert len(said) == 1 and "64x48 median" in said[0] and "96x64 median" in said[0]
    assert res["checkpoint"] == str(ckpt) and set(res["sizes"]) == {"64x48", "96x64"}
    for v in res["sizes"].values():
        assert len(v["times_ms"]) == 2 and v["median_ms"] > 0 and v["min_ms"] <= v["median_ms"]
    with pytest.raises(StudioError, match="not found"):
        bench_inference(sizes=((64, 48),), repeats=1, checkpoint=ckpt.parent / "missing.pt")


@pytest.mark.slow
def test_bf16_inference_stays_within_0_01_of_fp32_on_the_sample_scenes():
    """--precision bf16 (weights stored as bf16, the head in fp32) changes Q by at most 0.01."""
    from studio.pipeline import DetectParams, prepare
    from studio.quality import QualityInputs
    from studio.quality.network import InferenceParams, default_checkpoint
    from studio.scene_io import find_scenes, load_scene

    fp32 = NetworkQuality.load(default_checkpoint(), InferenceParams(precision="fp32"))
    bf16 = NetworkQuality.load(default_checkpoint(), InferenceParams(precision="bf16"))
    assert (fp32.precision, bf16.precision) == ("fp32", "bf16")
    assert bf16.model.encoder.conv1.weight.dtype == torch.bfloat16
    assert bf16.model.decoder[0].conv1[0].weight.dtype == torch.bfloat16
    assert bf16.model.head.weight.dtype == fp32.model.encoder.conv1.weight.dtype == torch.float32
    for path in find_scenes([str(Path(__file__).resolve().parents[2] / "sample_scenes")]):
        pr = prepare(load_scene(path), DetectParams(quality="analytic"))
        inp = QualityInputs(pr.scene, pr.prep, pr.geometry)
        assert np.abs(fp32.predict(inp) - bf16.predict(inp)).max() <= 0.01, path.name


def test_precision_auto_follows_the_cpu_flags():
    from studio.errors import StudioError
    from studio.quality.precision import cpu_has_bf16, resolve_precision

    cpu = torch.device("cpu")
    assert resolve_precision("auto", cpu) == ("bf16" if cpu_has_bf16() else "fp32")
    assert resolve_precision("fp32", cpu) == "fp32"
    with pytest.raises(StudioError, match="precision"):
        resolve_precision("fp8", cpu)


def test_inference_imports_no_training_code():
    """Loading the inference module pulls in neither the dataset nor the labels (training)."""
    import subprocess
    import sys

    from tests.conftest import REPO

    code = ("import sys, studio.quality.network; print(sorted(m for m in ('studio.quality.dataset',"
            " 'studio.quality.labels', 'studio.quality.training') "
            "if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


@pytest.mark.parametrize("given, expected", [(None, "PASSIVE"), ("ACTIVE", "ACTIVE")])
def test_import_studio_makes_openmp_wait_passively_unless_told(given, expected):
    """Spinning OpenMP threads cost the network 10x on a busy machine: studio asks for passive
    waiting after a short spin before torch loads its OpenMP runtime, unless the user set the
    variables."""
    import os
    import subprocess
    import sys

    from tests.conftest import REPO

    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    env["PYTHONPATH"] = str(REPO)
    if given:
        env["OMP_WAIT_POLICY"], env["GOMP_SPINCOUNT"] = given, "123"
    code = "import os, studio; print(os.environ['OMP_WAIT_POLICY'], os.environ['GOMP_SPINCOUNT'])"
    r = subprocess.run([sys.executable, "-c", code],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [expected, "123" if given else "10000"]  # a short spin first


class TestInputVersion:
    def test_version_2_reads_the_dominant_plane_and_version_3_the_support(self, tmp_path,
                                                                          real_scenes):
        # kpick_test: a packed layer of boxes fills 82 % of the view. Its dominant plane is the
        # layer's top, so version 2 feeds the boxes as floor (height ~0); the workspace
        # estimate puts the support below them, so version 3 feeds them about 10 cm up.
        from studio.pipeline import DetectParams, prepare
        from studio.scene_io import load_scene

        kpick = next(p for p in real_scenes if p.name == "kpick_test")
        pr = prepare(load_scene(kpick), DetectParams(quality="analytic", workspace="estimate"))
        assert pr.workspace.plane is not None
        inp = QualityInputs(pr.scene, pr.prep, pr.geometry, pr.workspace_mask,
                            pr.workspace.plane)
        fed = {}
        for version in (2, 3):
            path = save_checkpoint(tmp_path / f"in{version}.pt", QualityUNet(TINY),
                                   {"input_version": version})
            net = NetworkQuality.load(path)
            assert net.input_version == version

            def spy(image, v=version):  # the real forward pass is irrelevant here
                fed[v] = image
                return np.zeros(image.shape[1:], np.float32)

            net.predict_image = spy
            assert net.predict(inp).shape == pr.scene.shape
        assert abs(float(np.median(fed[2][1]))) < 0.1
        assert 0.7 < float(np.median(fed[3][1])) < 1.5

    def test_a_scene_with_an_empty_bin_image_and_no_workspace_uses_its_floor(self, tmp_path):
        # Version 3 without a support plane: the empty bin's dominant plane (1 m) is the
        # reference, so a box covering most of the view still stands 10 cm up.
        sc = boxes_scene(w=160, h=128, boxes=((10, 10, 150, 118, 0.9),))
        path = save_checkpoint(tmp_path / "in3.pt", QualityUNet(TINY), {"input_version": 3})
        net = NetworkQuality.load(path)
        fed = []
        net.predict_image = lambda image: fed.append(image) or np.zeros(image.shape[1:],
                                                                        np.float32)
        net.predict(_inputs(sc))
        assert float(np.median(fed[0][1])) == pytest.approx(1.0, abs=0.02)


class TestAdaptNorm:
    """``adapt_norm``: each image normalised by its own statistics (prediction-time BN)."""

    def test_loading_keeps_the_norms_and_follows_the_image(self, ckpt):
        from studio.quality.unet import ImageBatchNorm2d

        net = NetworkQuality.load(ckpt, device="cpu",
                                  params=InferenceParams(precision="fp32", adapt_norm=True))
        plain = NetworkQuality.load(ckpt, device="cpu", params=InferenceParams(precision="fp32"))
        assert sum(isinstance(m, ImageBatchNorm2d) for m in net.model.modules()) == 46
        torch.manual_seed(4)
        x = torch.randn(3, 64, 96).numpy()
        q, q_plain = net.predict_image(x), plain.predict_image(x)
        assert q.shape == q_plain.shape == (64, 96) and np.isfinite(q).all()
        assert float(np.abs(q - q_plain).max()) > 1e-3  # other statistics than the training's
        np.testing.assert_array_equal(net.predict_image(x), q)  # no state carried over

    def test_registry_and_detect_flag(self, ckpt, capsys):
        source, msg = get_quality_source("network", ckpt, adapt_norm=True)
        assert isinstance(source, NetworkQuality) and source.params.adapt_norm
        assert "image-adapted norms" in msg
        assert get_quality_source("network", ckpt)[0] is not source  # cached apart

    @pytest.mark.slow
    def test_shipped_network_on_a_real_tote_finds_at_least_as_many_grasps(self, real_scenes):
        """arc_test-image (real camera, empty-tote image for the truth): with adapted norms the
        shipped network returns at least as many grasps as without, every one on an object."""
        from studio.pipeline import detect
        from studio.quality.realcheck import _object_truth

        path = next(p for p in real_scenes if p.name == "arc_test-image")
        counts = {}
        for adapt in (False, True):
            det = detect(path, quality="network", adapt_norm=adapt)
            truth, _ = _object_truth(det.prepared.scene, det.prepared.prep)
            assert all(truth[g.pixel[1], g.pixel[0]] for g in det.grasps)
            counts[adapt] = len(det.grasps)
        assert counts[True] >= counts[False] and counts[True] > 0, counts


@pytest.mark.slow
def test_the_transfer_check_compares_areas_inside_the_workspace_not_shares_of_the_view():
    """A small box in a wide view (0.2 % of it: a far camera, or a few objects in a big tote)
    with a blind network is still pointed out and fused: the check compares what the two Q
    mark inside the workspace, and asks the analytic Q for a few graspable areas' worth
    (TRANSFER_MIN_AREAS x min_cluster_area_mm2 at the working scale). The same view without
    the box says nothing (the workspace drops the empty floor)."""
    from studio.pipeline import FUSED_SOURCE, DetectParams, prepare
    from studio.quality.analytic import TRANSFER_MIN_AREAS
    from tests.conftest import box_scene

    sc = box_scene(480, 640, box=(230, 250, 310, 340), f=400.0)
    box = sc.instances > 0
    assert box.mean() < 0.005  # under the floor of a share of the view
    pr = prepare(sc, DetectParams(quality="network"), _WeakNetwork())
    assert [m for m in pr.messages if "of the workspace graspable" in m]
    fused = prepare(sc, DetectParams(quality="auto"), _WeakNetwork())
    assert fused.quality_source == FUSED_SOURCE
    assert float(np.median(fused.quality[box])) > 0.5 and float(fused.quality[~box].max()) == 0
    area_px = TRANSFER_MIN_AREAS * 150.0 * fused.geometry.px_per_mm ** 2
    assert area_px < box.sum()  # the box is a few cup areas at this scale
    empty = dataclasses.replace(sc, depth_m=sc.background_depth_m.copy(),
                                instances=np.zeros_like(sc.instances))
    pr = prepare(empty, DetectParams(quality="auto"), _WeakNetwork())
    assert pr.quality_source == "network" and not [m for m in pr.messages if "analytic Q" in m]


class _WeakNetwork:
    """A stand-in learnt Q that sees the box of ``box_scene`` at 0.3 only (under the graspable
    threshold, as the shipped network on a camera unlike its training data) and nothing else."""

    name = "network"

    def predict(self, inputs: QualityInputs) -> np.ndarray:
        """Q = 0.3 on the box, 0 elsewhere."""
        return np.where(inputs.scene.instances > 0, 0.3, 0.0).astype(np.float32)


@pytest.mark.slow
def test_a_camera_unlike_the_training_data_is_pointed_out_and_auto_fuses():
    """A learnt Q that marks almost nothing graspable where the analytic Q marks the box:
    ``--quality network`` keeps it and says so (naming the way out), ``auto`` fuses the
    analytic Q in where the network sees the object; the floor stays 0 either way. On the
    bundled synthetic samples (the shipped network's own kind of data) nothing is said."""
    from studio.pipeline import FUSED_SOURCE, DetectParams, prepare
    from studio.quality.analytic import TRANSFER_RATIO, AnalyticQuality, transfer_note
    from studio.scene_io import find_scenes, load_scene
    from tests.conftest import box_scene

    sc = box_scene()
    box = sc.instances > 0
    pr = prepare(sc, DetectParams(quality="network"), _WeakNetwork())
    notes = [m for m in pr.messages if "the analytic Q" in m]
    assert len(notes) == 1 and "--quality analytic" in notes[0] and "--quality auto" in notes[0]
    assert pr.quality_source == "network" and float(pr.quality.max()) == pytest.approx(0.3)
    inputs = QualityInputs(pr.scene, pr.prep, pr.geometry, pr.workspace_mask, pr.workspace.plane)
    assert transfer_note(pr.quality, inputs, 0.5) == notes[0]
    qa = AnalyticQuality().predict(inputs)
    assert float((pr.quality >= 0.5).mean()) < TRANSFER_RATIO * float((qa >= 0.5).mean())
    assert transfer_note(qa, inputs, 0.5) is None  # the analytic Q marks as much as itself
    fused = prepare(sc, DetectParams(quality="auto"), _WeakNetwork())
    assert fused.quality_source == FUSED_SOURCE
    assert float(np.median(fused.quality[box])) > 0.5  # the box: the analytic Q's flatness
    assert float(fused.quality[~box].max()) == 0.0  # the floor: as the network left it
    root = Path(__file__).resolve().parents[2] / "sample_scenes"
    for path in find_scenes([str(root)]):
        pr = prepare(load_scene(path), DetectParams(quality="network"))
        assert not [m for m in pr.messages if "the analytic Q" in m], path.name
