"""``studio label``: automatic training labels (paper Eq. 1) with a preview image per scene."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..params.labels import LabelParams
from ._flags import add_param_flags, param_values

#: LabelParams fields that are flags of ``studio label``.
PARAM_FLAGS = ("w_std", "w_dist", "graspable_l_std", "truth_weight")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``label`` subcommand."""
    p = sub.add_parser(
        "label",
        help="write automatic grasp-quality labels (Eq. 1) for scene folders",
        description="Compute the paper's automatic labels L = w_Std (1 - S_Std) + w_Dist L_Dist on "
        "object pixels (instances.png, else background subtraction against "
        "background_depth.png) for every scene and write OUT/<scene>/label.png (uint16, "
        "0..65535 = 0..1), mask.png (object pixels, 255), clusters.png (uint16 ids), "
        "preview.png (input | S_Std | mask + clusters | L) and labels.json.",
    )
    p.add_argument("scenes", nargs="+", help="scene folders or folders of scene folders")
    p.add_argument("out", help="output folder (one sub-folder per scene)")
    p.add_argument("--size", metavar="WxH", default=None,
                   help="resample scenes to this size first (as training does)")
    add_param_flags(p, LabelParams, PARAM_FLAGS)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def parse_size(text: str | None) -> tuple[int, int] | None:
    """'WxH' -> (W, H); None stays None."""
    from ..errors import StudioError

    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError as exc:
        raise StudioError("size must be WxH", field="--size", expected="e.g. 320x200",
                          actual=text) from exc
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise StudioError("size out of range", field="--size", expected="16..8192", actual=text)
    return w, h


def run(args: argparse.Namespace) -> int:
    """Execute ``studio label``."""
    import cv2
    import numpy as np
    from tqdm import tqdm

    from ..errors import StudioError
    from ..geometry import GeometryParams, compute_geometry
    from ..sensor_noise import depth_noise_m, noise_adapted
    from ..preprocessing import preprocess_depth
    from ..quality.labels import make_labels
    from ..quality.preview import label_preview
    from ..fileio import atomic_write_bytes
    from ..scene_io import find_scenes, load_scene

    params = LabelParams(**param_values(args, PARAM_FLAGS))
    params.validate()
    size = parse_size(args.size)
    paths = find_scenes(args.scenes)
    if not paths:
        raise StudioError("no scene folders found", field="scenes", actual=args.scenes)
    out = Path(args.out)
    summary = []
    for path in tqdm(paths, desc="labelling", unit="scene", disable=args.quiet, dynamic_ncols=True):
        scene = load_scene(path)
        if size is not None:
            scene = scene.resized(*size)
        prep = preprocess_depth(scene.depth_m)
        geo = compute_geometry(prep.depth_m, scene.intrinsics, prep.working_depth_m,
                               noise_adapted(GeometryParams(),
                                             depth_noise_m(prep.depth_m, prep.measured)))
        lab = make_labels(scene, prep, geo, params)
        d = out / path.name
        d.mkdir(parents=True, exist_ok=True)
        images = {
            "label.png": np.rint(np.clip(lab.label, 0, 1) * 65535).astype(np.uint16),
            "mask.png": lab.object_mask.astype(np.uint8) * 255,
            "clusters.png": np.minimum(lab.clusters, 65535).astype(np.uint16),
            "preview.png": cv2.cvtColor(label_preview(scene, prep, geo, lab), cv2.COLOR_RGB2BGR),
        }
        for name, img in images.items():
            ok, buf = cv2.imencode(".png", img)
            if not ok:
                raise StudioError("cannot encode image", file=d / name)
            atomic_write_bytes(d / name, buf.tobytes())
        info = {"scene": str(path), "size": [scene.shape[1], scene.shape[0]],
                "mask_source": lab.mask_source, "object_fraction": float(lab.object_mask.mean()),
                "clusters": int(lab.clusters.max()), "mean_label_on_objects":
                float(lab.label[lab.object_mask].mean()) if lab.object_mask.any() else 0.0,
                "params": {"w_std": params.w_std, "w_dist": params.w_dist,
                           "graspable_l_std": params.graspable_l_std}}
        atomic_write_bytes(d / "labels.json", (json.dumps(info, indent=2) + "\n").encode())
        summary.append(info)
    if not args.quiet:
        print(f"labelled {len(summary)} scene(s) into {out}", file=sys.stderr)
    return 0
