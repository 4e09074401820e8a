"""Write the int8 calibration of the shipped quality network (studio/data/quality_unet_int8.json).

Usage: .venv/bin/python scripts/calibrate_int8.py [--out PATH] [--checkpoint PT] [SCENE ...]

Without scenes it generates the calibration set with `studio synth` into a temporary folder:
640x480, simple / typical / complex (3 each, seeds 500-502) and the close-range RealSense slice
(3, seeds 600-602), none of them a seed of the synthetic benchmark. Only synthetic scenes (with
quality_gt.png) are accepted: the real scenes are for evaluation, never for calibration. Each
scene is prepared as a detection would (pre-processing, geometry, workspace) and the network's
input at its working scale is observed (studio.quality.int8.calibrate).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from studio.pipeline import DetectParams, prepare  # noqa: E402
from studio.quality.int8 import calibrate, save_calibration  # noqa: E402
from studio.quality.network import (NetworkQuality, _checked_checkpoint, _pad32,  # noqa: E402
                                    calibration_path, default_checkpoint, InferenceParams)
from studio.scene_io import find_scenes, load_scene  # noqa: E402

#: The generated calibration set: (category, count, seed).
SYNTH_SET = (("all", 3, 500), ("closerange", 3, 600))


class _Recorder:
    """A quality source that keeps the network's working input of every scene it sees."""

    name = "calibration"

    def __init__(self, net: NetworkQuality) -> None:
        self.net, self.images = net, []

    def predict(self, inputs) -> np.ndarray:
        """Record the working image; Q is not needed."""
        img = self.net.working_image(inputs)
        x = torch.from_numpy(np.ascontiguousarray(img, np.float32))[None]
        self.images.append(_pad32(x)[0].contiguous(memory_format=torch.channels_last))
        return np.zeros(inputs.scene.shape, np.float32)


def _generate(out: Path) -> tuple[list[Path], str]:
    """Generate the synthetic calibration set into ``out``; (scene folders, how)."""
    how = []
    for category, count, seed in SYNTH_SET:
        cmd = [sys.executable, "-m", "studio", "synth", str(out), "--category", category,
               "--count", str(count), "--seed", str(seed), "--size", "640x480"]
        subprocess.run(cmd, check=True, cwd=REPO)
        how.append(" ".join(["studio", *cmd[3:5], "OUT", *cmd[5:]]))
    return find_scenes([str(out)]), "; ".join(how)


def main(argv: list[str] | None = None) -> int:
    """Calibrate and write the record."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", help="synthetic scene folders (default: generated)")
    ap.add_argument("--checkpoint", default=str(default_checkpoint()))
    ap.add_argument("--out", default=None, help="default: beside the checkpoint")
    args = ap.parse_args(argv)
    ckpt = Path(args.checkpoint)
    net = NetworkQuality.load(ckpt, InferenceParams(precision="fp32"))
    digest = _checked_checkpoint(ckpt)[2]
    with tempfile.TemporaryDirectory() as tmp:
        if args.scenes:
            scenes, how = find_scenes(args.scenes), " ".join(args.scenes)
        else:
            scenes, how = _generate(Path(tmp))
        real = [s for s in scenes if not (Path(s) / "quality_gt.png").is_file()]
        if real or not scenes:
            print(f"refused: not synthetic (no quality_gt.png): {real[:3]}", file=sys.stderr)
            return 2
        rec = _Recorder(net)
        for s in scenes:
            prepare(load_scene(s), DetectParams(), quality_source=rec)
        record = calibrate(net.model, rec.images, digest, how)
    out = save_calibration(record, args.out or calibration_path(ckpt))
    print(f"wrote {out}: {len(record['points'])} points from {len(rec.images)} scenes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
