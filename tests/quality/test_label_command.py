"""``studio label`` writes labels, masks and a preview for every scene of a folder."""

from __future__ import annotations

import json

import cv2
import numpy as np

from studio.cli import main
from studio.geometry import compute_geometry
from studio.preprocessing import preprocess_depth
from studio.quality.labels import make_labels
from studio.scene_io import load_scene, save_scene

from .conftest import boxes_scene


def test_label_folder_of_scenes(tmp_path):
    scenes = tmp_path / "scenes"
    save_scene(boxes_scene(), scenes / "a")
    save_scene(boxes_scene(boxes=((20, 40, 70, 90, 0.9),), instances=False, color=False), scenes / "b")
    out = tmp_path / "labels"
    assert main(["label", str(scenes), str(out), "--quiet"]) == 0
    for name, source in (("a", "instances"), ("b", "background")):
        d = out / name
        info = json.loads((d / "labels.json").read_text())
        assert info["mask_source"] == source and info["clusters"] == 1
        lab_png = cv2.imread(str(d / "label.png"), cv2.IMREAD_UNCHANGED)
        mask_png = cv2.imread(str(d / "mask.png"), cv2.IMREAD_UNCHANGED)
        preview = cv2.imread(str(d / "preview.png"))
        # The written label is make_labels on the re-loaded scene, quantised to 16 bits.
        sc = load_scene(scenes / name)
        prep = preprocess_depth(sc.depth_m)
        lab = make_labels(sc, prep, compute_geometry(prep.depth_m, sc.intrinsics, prep.working_depth_m))
        assert lab_png.dtype == np.uint16 and lab_png.shape == sc.shape
        np.testing.assert_allclose(lab_png / 65535.0, lab.label, atol=1 / 65535)
        np.testing.assert_array_equal(mask_png > 0, lab.object_mask)
        h, w = sc.shape
        assert preview.shape == (h, 4 * w + 12, 3)
        assert lab_png.max() > 60000  # the box centre scores ~1


def test_label_resizes_and_refuses_unlabelable(tmp_path, capsys):
    save_scene(boxes_scene(), tmp_path / "s" / "a")
    assert main(["label", str(tmp_path / "s"), str(tmp_path / "o"), "--size", "80x64", "--quiet"]) == 0
    assert cv2.imread(str(tmp_path / "o" / "a" / "label.png"), cv2.IMREAD_UNCHANGED).shape == (64, 80)
    save_scene(boxes_scene(instances=False, background=False), tmp_path / "bare")
    assert main(["label", str(tmp_path / "bare"), str(tmp_path / "o2"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "instances.png or background_depth.png" in err and "bare" in err
    assert main(["label", str(tmp_path / "s"), str(tmp_path / "o3"), "--size", "huge"]) == 2
