"""Benchmarks that print figures: matching (fast path vs reference, same inputs, same run).

The fast path runs in a fresh child process so that its peak resident memory is its own (the
float64 FFT reference needs far more and runs in the parent afterwards).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from .errors import StudioError
from .machine import cpu_capability, machine_info

__all__ = ["synthetic_inputs", "bench_matching", "bench_collision", "bench_detect", "machine_info"]


def synthetic_inputs(width: int, height: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A bin-like Q (H, W) in [0, 1] and unit normals (H, W, 3) from a smooth random surface.

    Smooth random height field (blobs of ~40 px) with creases, so that scores, penalties and
    argmaxes vary over the image as in a real scene; deterministic for a seed.
    """
    import cv2

    rng = np.random.default_rng(seed)
    h, w = height, width
    z = cv2.GaussianBlur(rng.normal(size=(h, w)).astype(np.float32), (0, 0), 12) * 400.0
    blocks = cv2.resize(rng.random((max(1, h // 80), max(1, w // 80))).astype(np.float32),
                        (w, h), interpolation=cv2.INTER_NEAREST)
    z = z + blocks * 20.0  # steps between blocks: creases and edges
    gy, gx = np.gradient(z)
    n = np.stack([gx, gy, -np.ones_like(z)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    spread = cv2.blur(n, (7, 7))
    q = np.clip(np.linalg.norm(spread, axis=-1) ** 8, 0, 1)
    q *= cv2.resize((rng.random((h // 40 + 1, w // 40 + 1)) > 0.25).astype(np.float32), (w, h),
                    interpolation=cv2.INTER_NEAREST)
    return q.astype(np.float32), n.astype(np.float32)


def _footprints(path: str | None):
    """The benchmark footprints: the linear 3-cup gripper's four activation groups."""
    from .footprints import default_library_dir, load_gripper

    g = load_gripper(path or default_library_dir() / "linear-3cup.yaml")
    return g.footprints()


def _fast_child(conn, width: int, height: int, px_per_mm: float, step: float, repeats: int,
                out_path: str, footprint_file: str | None) -> None:
    """Child process: time the fast path, save its maps, report times and peak RSS."""
    from .matching import MatchParams, match_footprints

    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    q, n = synthetic_inputs(width, height)
    fps = _footprints(footprint_file)
    p = MatchParams(px_per_mm=px_per_mm, rotation_step_deg=step)
    t0 = time.perf_counter()
    res = match_footprints(q, n, fps, p)  # warm-up: compiles the fused kernels
    warm = (time.perf_counter() - t0) * 1e3
    times, cpu, parts = [], [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        res = match_footprints(q, n, fps, p)
        times.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
        parts.append(res.timings_ms)
    np.savez(out_path, o_q=res.o_q, o_type=res.o_type, o_rot=res.o_rot)
    conn.send({
        "times_ms": times, "cpu_ms": cpu, "warmup_ms": warm, "backend": res.backend,
        "channels": len(res.channels),
        "distinct_channels": sum(c.duplicate_of is None for c in res.channels),
        "parts_ms": {k: statistics.median(p_[k] for p_ in parts) for k in parts[0]},
        "baseline_rss_mb": base,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    })
    conn.close()


def _check_bench_args(width: int, height: int, px_per_mm: float, step: float, repeats: int,
                      footprint_file: str | None) -> None:
    """Refuse bad benchmark arguments in this process, before the child is spawned."""
    from .matching import MatchParams

    for name, v in (("--width", width), ("--height", height)):
        if not 16 <= v <= 8192:
            raise StudioError("image size out of range", field=name, expected="16..8192 pixels",
                              actual=v)
    if repeats < 1:
        raise StudioError("must be at least 1", field="--repeats", actual=repeats)
    MatchParams(px_per_mm=px_per_mm, rotation_step_deg=step).validate()
    _footprints(footprint_file)


def bench_matching(
    width: int = 1280, height: int = 800, px_per_mm: float = 2.0, rotation_step_deg: float = 5.0,
    repeats: int = 7, reference: bool = True, footprint_file: str | None = None,
    log=print,
) -> dict[str, Any]:
    """Time the fast path (median of ``repeats``) and the reference on the same inputs."""
    _check_bench_args(width, height, px_per_mm, rotation_step_deg, repeats, footprint_file)
    ctx = mp.get_context("spawn")
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "fast.npz")
        parent, child = ctx.Pipe(duplex=False)
        log(f"fast path: {width}x{height}, {px_per_mm} px/mm, {rotation_step_deg} deg steps, "
            f"{repeats} runs (child process)")
        proc = ctx.Process(target=_fast_child, args=(child, width, height, px_per_mm,
                                                     rotation_step_deg, repeats, out,
                                                     footprint_file))
        proc.start()
        child.close()
        try:
            fast = parent.recv()
        except EOFError:
            proc.join()
            raise StudioError("the benchmark's child process failed (its error is printed "
                              "above)", field="exit code", actual=proc.exitcode) from None
        proc.join()
        fast_maps = dict(np.load(out))
    result: dict[str, Any] = {
        "width": width, "height": height, "px_per_mm": px_per_mm,
        "footprints": len(_footprints(footprint_file)), "rotation_step_deg": rotation_step_deg,
        "channels": fast["channels"], "distinct_channels": fast["distinct_channels"],
        "backend": fast["backend"],
        "fast_ms": statistics.median(fast["times_ms"]), "fast_min_ms": min(fast["times_ms"]),
        "fast_cpu_ms": statistics.median(fast["cpu_ms"]),
        "fast_parts_ms": fast["parts_ms"], "warmup_ms": fast["warmup_ms"],
        "peak_rss_mb": fast["peak_rss_mb"], "baseline_rss_mb": fast["baseline_rss_mb"],
        "paper_gpu_ms": 372.0,
    }
    log(f"fast path: median {result['fast_ms']:.0f} ms (min {result['fast_min_ms']:.0f}; CPU "
        f"time {result['fast_cpu_ms']:.0f} ms, all threads), "
        f"warm-up {fast['warmup_ms']:.0f} ms, peak RSS {fast['peak_rss_mb']:.0f} MB")
    if reference:
        from .matching import MatchParams, match_reference

        log("reference (full kernels, float64 FFT): one run ...")
        q, n = synthetic_inputs(width, height)
        p = MatchParams(px_per_mm=px_per_mm, rotation_step_deg=rotation_step_deg)
        t0 = time.perf_counter()
        ref = match_reference(q, n, _footprints(footprint_file), p)
        result["reference_ms"] = (time.perf_counter() - t0) * 1e3
        diff = np.abs(fast_maps["o_q"].astype(np.float64) - ref.o_q.astype(np.float64))
        same = (fast_maps["o_type"] == ref.o_type) & (fast_maps["o_rot"] == ref.o_rot)
        result["max_abs_diff"] = float(diff.max())
        result["argmax_agreement"] = float(same.mean())
        result["speedup"] = result["reference_ms"] / result["fast_ms"]
        log(f"reference: {result['reference_ms']:.0f} ms; max |O_Q fast - O_Q ref| = "
            f"{result['max_abs_diff']:.2e}; same (type, yaw) at {100 * result['argmax_agreement']:.3f}%"
            f" of pixels; speed-up x{result['speedup']:.0f}")
    result["machine"] = machine_info()
    return result


def bench_collision(scene: str | None = None, candidates: int = 200, repeats: int = 7,
                    log=print) -> dict[str, Any]:
    """Time the vectorised collision check of ``candidates`` grasps at 640x480 against a dense
    baseline in the same run (every pixel of each candidate's window, one candidate at a time)."""
    import dataclasses

    from .collision import CollisionParams, check_collisions, confirm_collision, nearest_depth
    from .pipeline import DetectParams, match_and_pose, prepare
    from .poses import grasps_top_pixels
    from .scene_io import load_scene

    if not 1 <= candidates <= 5000 or not 1 <= repeats <= 100:
        raise StudioError("out of range", field="candidates / repeats",
                          expected="1..5000 / 1..100", actual=(candidates, repeats))
    from .resources import sample_scenes_dir

    path = Path(scene) if scene else sample_scenes_dir() / "typical_0000"
    sc = load_scene(path)
    sc = sc.resized(640, 480) if sc.shape != (480, 640) else sc
    params = DetectParams(quality="analytic")
    prep = prepare(sc, params)
    from .footprints import load_library

    det = match_and_pose(prep, load_library(), dataclasses.replace(
        params, collision=CollisionParams(collision_check=False)))
    geo = prep.geometry
    grasps = grasps_top_pixels(det.match, prep.quality, geo.points_m, geo.normals,
                               prep.prep.measured, candidates)
    pos = np.array([g.position for g in grasps])
    rot = np.stack([g.rotation for g in grasps])
    fps = [g.footprint for g in grasps]
    cp = CollisionParams()
    args = (pos, rot, fps, geo.points_m, prep.prep.measured, sc.intrinsics, None)
    check_collisions(*args, cp)  # warm-up (shapes cached)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ok, clear = check_collisions(*args, cp)
        times.append((time.perf_counter() - t0) * 1e3)
    t0 = time.perf_counter()
    dense = [check_collisions(pos[i:i + 1], rot[i:i + 1], fps[i:i + 1], geo.points_m,
                              prep.prep.measured, sc.intrinsics, None,
                              dataclasses.replace(cp, samples=256)) for i in range(len(fps))]
    ref_ms = (time.perf_counter() - t0) * 1e3
    ok_ref = np.array([d[0][0] for d in dense])
    clear_ref = np.array([d[1][0] for d in dense])
    # the per-pixel test of the candidates that a detection keeps (only those are traced)
    depth = nearest_depth(geo.points_m[..., 2])
    kept = list(np.flatnonzero(ok)[:20])
    t0 = time.perf_counter()
    ray = [confirm_collision(pos[i], rot[i], fps[i], depth, sc.intrinsics, cp, prep.depth_noise_m,
                             float(clear[i])) for i in kept]
    ray_ms = (time.perf_counter() - t0) * 1e3
    result = {
        "scene": path.name, "width": 640, "height": 480, "candidates": len(fps),
        "samples_per_side": cp.samples, "fast_ms": statistics.median(times),
        "fast_min_ms": min(times), "dense_reference_ms": ref_ms,
        "speedup": ref_ms / statistics.median(times),
        "colliding": int((~ok).sum()), "colliding_dense": int((~ok_ref).sum()),
        "decision_agreement": float((ok == ok_ref).mean()),
        "max_clearance_excess_mm": float(np.max(clear - clear_ref)),
        "budget_ms": 50.0,
        "ray_check_grasps": len(kept),
        "ray_check_ms_per_grasp": ray_ms / max(len(kept), 1),
        "ray_check_rejected": int(sum(not r[0] for r in ray)),
        "machine": machine_info(),
    }
    log(f"collision check: {result['candidates']} candidates at 640x480 in "
        f"{result['fast_ms']:.1f} ms (median of {repeats}); dense 256x256 samples one by one: "
        f"{ref_ms:.0f} ms; same decision for {100 * result['decision_agreement']:.1f} %; "
        f"{result['colliding']} colliding; per-pixel test of {len(kept)} kept candidates: "
        f"{result['ray_check_ms_per_grasp']:.2f} ms each, {result['ray_check_rejected']} rejected")
    return result


#: The paper's time per frame for the whole pipeline (ms), quoted beside ours.
PAPER_TOTAL_MS = 628.0
STAGES = ("preprocess", "geometry", "workspace", "quality", "matching", "poses")
#: Target: a cold ``studio detect`` at most this much longer than ``python -c "import torch"``.
COLD_OVER_TORCH_S = 0.8


def _bench_scene(scene: str | None) -> Path:
    """The benchmark scene: the given folder, else arc_test-image (real, 640x480), else a sample."""
    if scene:
        return Path(scene)
    from .scene_io import is_scene_dir

    repo = Path(__file__).resolve().parent.parent
    for p in (repo.parent / "shared" / "real_scenes" / "arc_test-image",
              Path("/work/shared/real_scenes/arc_test-image")):
        if is_scene_dir(p):
            return p
    return repo / "sample_scenes" / "typical_0000"


def _cold_run(scene: Path | None, out: Path, backend: str | None,
              quality: str = "auto") -> tuple[float, float]:
    """Wall and CPU time (s) of one fresh ``studio detect`` process on ``scene``, imports
    included (CPU: user + system of the child, every thread); with ``scene`` None, of
    ``python -c "import torch"`` instead (the floor of any cold start)."""
    import subprocess
    import sys

    repo = Path(__file__).resolve().parent.parent
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(repo),
                                                                   os.environ.get("PYTHONPATH")])))
    if backend:
        env["STUDIO_MATCH_BACKEND"] = backend
    cmd = (["-c", "import torch"] if scene is None else
           ["-m", "studio", "detect", str(scene), "--out", str(out), "--quiet", "--quality",
            quality])
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, *cmd], env=env, capture_output=True, text=True,
                       timeout=900)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if r.returncode != 0:
        raise StudioError(f"the cold-start run failed: {r.stderr.strip()[-300:]}",
                          field="exit code", actual=r.returncode)
    return wall, cpu


def _warm(scene, grippers, repeats: int, backend: str | None,
          quality: str = "auto") -> dict[str, Any]:
    """Median total and per-stage times (ms) of ``repeats`` detections after one warm-up."""
    import contextlib

    from .matching import backend_override
    from .pipeline import detect

    ctx = backend_override(backend) if backend else contextlib.nullcontext()
    with ctx:
        det = detect(scene, grippers, quality=quality)  # warm-up: network loaded, kernels built
        runs = []
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            d = detect(scene, grippers, quality=quality)
            runs.append(dict(d.timings_ms, wall=(time.perf_counter() - t0) * 1e3,
                             cpu=(time.process_time() - c0) * 1e3))
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    return {"warm_ms": med["wall"], "cpu_ms": med["cpu"],
            "stages_ms": {k: med.get(k, 0.0) for k in STAGES},
            "backend": det.match.backend, "grasps": len(det.grasps),
            "quality_source": det.prepared.quality_source}


def bench_detect(scene: str | None = None, repeats: int = 5, cold_runs: int = 3,
                 backends: tuple[str, ...] = (), log=print, quality: str = "auto",
                 precision: str | None = None) -> dict[str, Any]:
    """Cold start (fresh processes) and warm per-frame time of ``studio detect`` at 640x480 and
    1280x800, per stage; with ``backends``, the same for each matching backend, alternated.
    ``quality``: the detections' quality source; ``precision`` (fp32, bf16, int8): what the
    network's ``precision auto`` resolves to, in this process and the fresh ones."""
    if precision is not None:
        from .quality.network import INFERENCE_PRECISIONS, PRECISION_ENV

        if precision not in INFERENCE_PRECISIONS[1:]:
            raise StudioError("unknown precision", field="--precision",
                              expected=" | ".join(INFERENCE_PRECISIONS[1:]), actual=precision)
        os.environ[PRECISION_ENV] = precision
    from .footprints import load_library
    from .quality.precision import cpu_has_bf16
    from .scene_io import load_scene, save_scene

    if not 1 <= repeats <= 100 or not 1 <= cold_runs <= 20:
        raise StudioError("out of range", field="repeats / cold_runs",
                          expected="1..100 / 1..20", actual=(repeats, cold_runs))
    path = _bench_scene(scene)
    sc = load_scene(path)
    grippers = load_library()
    sizes = {"640x480": sc if sc.shape == (480, 640) else sc.resized(640, 480),
             "1280x800": sc.resized(1280, 800)}
    names = [None, *backends]
    result: dict[str, Any] = {"scene": path.name, "captured": f"{sc.shape[1]}x{sc.shape[0]}"}
    with tempfile.TemporaryDirectory() as tmp:
        cold_scene = path if sc.shape == (480, 640) else save_scene(sizes["640x480"],
                                                                    Path(tmp) / "scene")
        cold: dict[Any, list[float]] = {b: [] for b in names}
        cold_cpu: list[float] = []
        torch_s: list[float] = []
        for i in range(cold_runs):  # alternate the backends, so that load changes hit all
            torch_s.append(_cold_run(None, Path(tmp) / "out.json", None)[0])
            for b in names:
                wall, cpu = _cold_run(cold_scene, Path(tmp) / "out.json", b, quality)
                cold[b].append(wall)
                if b is None:
                    cold_cpu.append(cpu)
                log(f"cold start {i + 1}/{cold_runs} ({b or 'auto'}): {wall:.2f} s "
                    f"(CPU {cpu:.2f} s; python -c 'import torch' just before: "
                    f"{torch_s[-1]:.2f} s)")
    result["cold_s"] = statistics.median(cold[None])
    result["cold_runs_s"] = cold[None]
    result["cold_cpu_s"] = statistics.median(cold_cpu)
    result["import_torch_s"] = statistics.median(torch_s)
    result["import_torch_runs_s"] = torch_s
    result["cold_minus_import_torch_s"] = result["cold_s"] - result["import_torch_s"]
    result["cold_over_torch_budget_s"] = COLD_OVER_TORCH_S
    warm = {size: _warm(s, grippers, repeats, None, quality) for size, s in sizes.items()}
    result["warm_ms"] = {size: w["warm_ms"] for size, w in warm.items()}
    result["warm_cpu_ms"] = {size: w["cpu_ms"] for size, w in warm.items()}
    result["stages_ms"] = {size: w["stages_ms"] for size, w in warm.items()}
    result["backend"] = warm["640x480"]["backend"]
    result["grasps"] = {size: w["grasps"] for size, w in warm.items()}
    result["paper_ms"] = PAPER_TOTAL_MS
    result["ratio_to_paper"] = {size: ms / PAPER_TOTAL_MS for size, ms in result["warm_ms"].items()}
    if backends:
        result["by_backend"] = {b: {"cold_s": statistics.median(cold[b]),
                                    "warm_ms_640x480": _warm(sizes["640x480"], grippers, repeats,
                                                             b, quality)["warm_ms"]}
                                for b in backends}
    result["amx_bf16"] = cpu_has_bf16()
    result["cpu_capability"] = cpu_capability()
    result["quality_source"] = warm["640x480"]["quality_source"]
    result["quality"] = quality
    result["precision"] = _network_precision()
    result["load_average"] = list(os.getloadavg())
    result["machine"] = machine_info()
    cap = result["cpu_capability"]
    log(f"CPU: {result['machine']['cpu']}, {cap['vector']} (torch kernels: {cap['torch']}; "
        f"native bf16: {'yes' if cap['bf16'] else 'no'}); network precision "
        f"{result['precision']} ({_PRECISION_TEXT[result['precision']]}), quality "
        f"{quality}: source {result['quality_source']}")
    log(f"detect cold start {result['cold_s']:.2f} s (median of {cold_runs} fresh processes, "
        f"imports included; {result['backend']}); python -c 'import torch' "
        f"{result['import_torch_s']:.2f} s; difference {result['cold_minus_import_torch_s']:.2f} s"
        f" (target <= {COLD_OVER_TORCH_S} s); warm " + ", ".join(
            f"{k} {v:.0f} ms (x{v / PAPER_TOTAL_MS:.2f} the paper's {PAPER_TOTAL_MS:.0f} ms)"
            for k, v in result["warm_ms"].items())
        + f"; load average {result['load_average'][0]:.1f}")
    return result


_PRECISION_TEXT = {"bf16": "bf16 autocast", "fp32": "fp32", "int8": "int8 convolutions"}


def _network_precision() -> str:
    """The precision the shipped quality network runs at here by default ("bf16", "fp32" or
    "int8")."""
    import torch

    from .quality.network import InferenceParams, default_checkpoint, inference_precision

    return inference_precision(InferenceParams().precision, torch.device("cpu"),
                               default_checkpoint())
