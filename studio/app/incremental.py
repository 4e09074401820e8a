"""Incremental matching: an edit to one gripper re-matches only that gripper's footprints.

The matching's O_Q / O_Type / O_Rot are a max / argmax over channels, and channels are grouped
by footprint (gripper-major), so the result for a library is the max over per-gripper results.
The only coupling between grippers is the footprint-preference weight
w_f = (area_f / largest area)^gamma: matched alone, a gripper's footprints are weighted by its
own largest area M_G, and in the library by the library's largest area M. The two differ by the
common factor c_G = (M_G / M)^gamma for all of that gripper's channels, so the library score
is c_G times the per-gripper score and the per-gripper argmax is unchanged. Ties between
grippers go to the earlier gripper, as ties between channels go to the lower channel index in
:func:`match_footprints`. Equal to matching the library at once up to float32 rounding of the
rescale (``tests/app`` checks it against :func:`match_and_pose`).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Sequence

import numpy as np

from ..footprints import Gripper
from ..matching import MatchResult, match_footprints
from ..pipeline import Detection, DetectParams, Prepared, match_params, pose_grasps

__all__ = ["IncrementalMatcher", "combine_results"]


def combine_results(parts: Sequence[MatchResult], preference: float) -> MatchResult:
    """The library result from per-gripper results (in library order)."""
    max_all = max(f.area_mm2 for r in parts for f in r.footprints)
    first = parts[0]
    o_q = np.full(first.o_q.shape, -1.0, np.float32)
    o_type = np.zeros(first.o_q.shape, np.int16)
    o_rot = np.zeros(first.o_q.shape, np.int16)
    footprints, channels = [], []
    off_f = off_c = 0
    for r in parts:
        c_g = np.float32((max(f.area_mm2 for f in r.footprints) / max_all) ** preference)
        score = r.o_q * c_g
        take = score > o_q
        o_q = np.where(take, score, o_q)
        o_type = np.where(take, r.o_type + off_f, o_type).astype(np.int16)
        o_rot = np.where(take, r.o_rot, o_rot).astype(np.int16)
        footprints.extend(r.footprints)
        for ch in r.channels:
            channels.append(dataclasses.replace(
                ch, index=ch.index + off_c, footprint=ch.footprint + off_f,
                weight=ch.weight * float(c_g),
                duplicate_of=None if ch.duplicate_of is None else ch.duplicate_of + off_c))
        off_f += len(r.footprints)
        off_c += len(r.channels)
    timings = {"total": sum(r.timings_ms.get("total", 0.0) for r in parts)}
    return MatchResult(o_q=np.maximum(o_q, 0.0), o_type=o_type, o_rot=o_rot,
                       footprints=footprints, channels=channels, params=first.params,
                       timings_ms=timings, backend=first.backend)


class IncrementalMatcher:
    """match_and_pose with per-gripper results cached for the prepared scene and parameters."""

    def __init__(self) -> None:
        self._cache: dict[tuple, tuple[Gripper, MatchResult]] = {}
        self._context: tuple = ()
        self.rematched: list[str] = []
        """Names of the grippers matched (not cached) by the last call."""

    def match_and_pose(self, prepared: Prepared, grippers: Sequence[Gripper],
                       params: DetectParams) -> Detection:
        """Same result as :func:`studio.pipeline.match_and_pose` for a list of grippers."""
        t0 = time.perf_counter()
        mp = match_params(prepared, params)
        # Everything but the grippers that a per-gripper result depends on; the preference is
        # in it too because per-gripper scores include their own (local) weights.
        context = (id(prepared), mp)
        if context != self._context:
            self._cache.clear()
            self._context = context
            self._prepared = prepared  # keeps id(prepared) from being reused while cached
        parts, keep, self.rematched = [], {}, []
        for g in grippers:
            key = (id(g),)
            hit = self._cache.get(key)
            if hit is None or hit[0] is not g:
                hit = (g, match_footprints(prepared.quality, prepared.geometry.normals,
                                           g.footprints(), mp))
                self.rematched.append(g.name)
            keep[key] = hit
            parts.append(hit[1])
        self._cache = keep
        match = combine_results(parts, mp.footprint_preference)
        t1 = time.perf_counter()
        grasps, rejected = pose_grasps(prepared, match, params)  # as match_and_pose does
        t2 = time.perf_counter()
        timings = dict(prepared.timings_ms)
        timings.update({"matching": (t1 - t0) * 1e3, "poses": (t2 - t1) * 1e3})
        return Detection(grasps, prepared, match, params, timings, rejected)
