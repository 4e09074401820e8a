"""``studio bench``: benchmarks that print figures (matching, inference, dashboard)."""

from __future__ import annotations

import argparse
import json

from ..params import MatchParams
from ._flags import add_param_flags


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bench`` subcommand and its benchmarks."""
    p = sub.add_parser(
        "bench",
        help="run a benchmark and print its figures",
        description="Benchmarks measured in one run against a baseline on the same inputs. "
        "With --json the last line printed is a JSON object of the figures.",
    )
    bsub = p.add_subparsers(dest="bench", metavar="BENCH")
    bsub.required = True

    m = bsub.add_parser("matching", help="fast footprint matching vs the FFT reference",
                        description="Time the fast matching path (median of --repeats runs in a "
                        "fresh process, after a warm-up that compiles its kernels) and the "
                        "float64 FFT reference on the same synthetic Q and normals: the linear "
                        "3-cup gripper's 4 activation groups x (180 / step) yaws. Reports "
                        "fast_ms (and fast_cpu_ms, its CPU time), reference_ms, max_abs_diff (of O_Q) and "
                        "peak_rss_mb (fast path).")
    m.add_argument("--width", type=int, default=1280, help="image width in pixels (default 1280)")
    m.add_argument("--height", type=int, default=800, help="image height in pixels (default 800)")
    # the paper's cell: 2 pixels per mm
    add_param_flags(m, MatchParams, ("px_per_mm", "rotation_step_deg"), defaults={"px_per_mm": 2.0})
    m.add_argument("--repeats", type=int, default=7, help="timed runs of the fast path (default 7)")
    m.add_argument("--no-reference", action="store_true",
                   help="skip the (slow) reference run: timing and memory only")
    m.add_argument("--footprint", default=None, help="gripper YAML to use instead of linear-3cup")
    m.add_argument("--json", action="store_true", help="print the figures as JSON on the last line")
    m.set_defaults(func=run_matching)

    i = bsub.add_parser("inference", help="quality network inference time",
                        description="Median inference time of the quality network at 640x480 and "
                        "1280x800 on this machine.")
    i.add_argument("--repeats", type=int, default=5, help="timed runs per size (default 5)")
    i.add_argument("--json", action="store_true", help="print the figures as JSON on the last line")
    i.set_defaults(func=run_inference)

    d = bsub.add_parser("dashboard", help="dashboard edit-to-update latency",
                        description="Median time from a GUI edit (a cup radius, set through the "
                        "real viser GUI handle) to the finished scene update, over many edits, "
                        "at the dashboard's working resolution, with the default gripper library.")
    d.add_argument("scenes", nargs="*", help="scene folders (default: the sample scenes)")
    d.add_argument("--edits", type=int, default=50, help="number of edits (default 50)")
    d.add_argument("--max-side", type=int, default=None,
                   help="working resolution, longer side in pixels (default: the dashboard's)")
    d.add_argument("--json", action="store_true", help="print the figures as JSON on the last line")
    d.set_defaults(func=run_dashboard)

    c = bsub.add_parser("collision", help="collision check of candidate grasps",
                        description="Time the vectorised collision check (gripper body, cups and "
                        "approach vs the measured cloud) of --candidates grasps on a 640x480 "
                        "scene (median of --repeats), against a dense baseline in the same run "
                        "that checks every pixel of each candidate's window one candidate at a "
                        "time; reports fast_ms, dense_reference_ms, speedup and how often the two "
                        "agree. Budget: 200 candidates in 50 ms.")
    c.add_argument("scene", nargs="?", default=None,
                   help="scene folder (default: sample_scenes/typical_0000, resized to 640x480)")
    c.add_argument("--candidates", type=int, default=200, help="candidate grasps (default 200)")
    c.add_argument("--repeats", type=int, default=7, help="timed runs (default 7)")
    c.add_argument("--json", action="store_true", help="print the figures as JSON on the last line")
    c.set_defaults(func=run_collision)

    t = bsub.add_parser("detect", help="studio detect: cold start and warm time per frame",
                        description="The whole pipeline on a real 640x480 scene (default "
                        "../shared/real_scenes/arc_test-image, else a sample scene): cold_s = wall "
                        "time of a fresh `studio detect` process, imports included (median of "
                        "--cold-runs), beside import_torch_s, a fresh `python -c \"import torch\"` run before "
                        "each (the floor of any cold start), and cold_minus_import_torch_s, "
                        "their difference; warm_ms = median time per frame in a running process at "
                        "640x480 and 1280x800 (the scene resampled), with each stage's time; "
                        "beside the paper's 628 ms per frame; cold_cpu_s and warm_cpu_ms are the "
                        "same runs' CPU time (every thread), which a busy machine inflates far "
                        "less than wall time. Also the machine, the load average, the CPU's "
                        "vector units (cpu_capability: AVX2, AVX-512 or AMX, and torch's own "
                        "reading) and the network's precision (bf16 autocast or fp32).")
    t.add_argument("scene", nargs="?", default=None, help="scene folder (default: arc_test-image)")
    t.add_argument("--repeats", type=int, default=5, help="timed warm runs per size (default 5)")
    t.add_argument("--cold-runs", type=int, default=3, help="fresh processes timed (default 3)")
    t.add_argument("--backends", default="",
                   help="comma-separated matching backends to compare as well (native, "
                        "compiled, eager): cold start and warm 640x480 time of each")
    t.add_argument("--quality", default="auto", choices=("auto", "network", "analytic"),
                   help="grasp-quality source of the detections (default auto)")
    t.add_argument("--precision", default=None, choices=("fp32", "bf16", "int8"),
                   help="what the network's precision auto resolves to, here and in the fresh "
                        "processes (default: the machine's choice: bf16 where native, else int8 "
                        "where calibrated, else fp32)")
    t.add_argument("--json", action="store_true", help="print the figures as JSON on the last line")
    t.set_defaults(func=run_detect)


def _emit(result: dict, as_json: bool) -> int:
    """Print the result: a readable summary, plus the JSON object last when asked."""
    if as_json:
        print(json.dumps(result))
    return 0


def _scenes(args: argparse.Namespace) -> list | None:
    """The scenes given, else the shipped sample scenes (installed or checkout), else None."""
    from ..resources import default_scenes

    return args.scenes or default_scenes() or None


def run_matching(args: argparse.Namespace) -> int:
    """Execute ``studio bench matching``."""
    from ..benchmarks import bench_matching

    res = bench_matching(args.width, args.height, args.px_per_mm, args.rotation_step_deg,
                         args.repeats, not args.no_reference, args.footprint)
    return _emit(res, args.json)


def run_inference(args: argparse.Namespace) -> int:
    """Execute ``studio bench inference``."""
    from ..errors import StudioError

    try:
        from ..quality.network import bench_inference
    except ImportError as exc:
        raise StudioError(f"the quality network is unavailable in this build: {exc}") from exc
    return _emit(bench_inference(repeats=args.repeats), args.json)


def run_dashboard(args: argparse.Namespace) -> int:
    """Execute ``studio bench dashboard``."""
    from ..errors import StudioError

    from ..matching import set_long_running

    set_long_running()
    try:
        from ..app.bench import bench_dashboard
    except ImportError as exc:
        raise StudioError(f"the dashboard is unavailable in this build: {exc}") from exc
    return _emit(bench_dashboard(_scenes(args), args.edits, args.max_side), args.json)


def run_collision(args: argparse.Namespace) -> int:
    """``studio bench collision``."""
    from ..benchmarks import bench_collision

    return _emit(bench_collision(args.scene, args.candidates, args.repeats), args.json)


def run_detect(args: argparse.Namespace) -> int:
    """Execute ``studio bench detect``."""
    from ..benchmarks import bench_detect
    from ..errors import StudioError
    from ..matching import BACKENDS

    backends = tuple(b.strip() for b in args.backends.split(",") if b.strip())
    bad = [b for b in backends if b not in BACKENDS or b == "auto"]
    if bad:
        raise StudioError("unknown backend", field="--backends",
                          expected="native, compiled, eager", actual=",".join(bad))
    return _emit(bench_detect(args.scene, args.repeats, args.cold_runs, backends,
                              quality=args.quality, precision=args.precision), args.json)
