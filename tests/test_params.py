"""Parameter dataclasses: every field declared and checked, NaN / inf / arbitrary values in any
field give a StudioError or a valid result (hypothesis), and the CLI flags come from them."""

from __future__ import annotations

import argparse
import dataclasses
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import studio
from studio.commands._flags import add_param_flags, param_values
from studio.errors import StudioError
from studio.params import DetectParams, MatchParams, Params, leaf_fields, spec_of
from studio.params.spec import field_types
from studio.quality.analytic import AnalyticQuality, ForegroundParams
from studio.quality.labels import LabelParams
from studio.quality.network import InferenceParams
from studio.params.stages import EstimateParams
from tests.conftest import box_scene

#: Every parameter dataclass of the product (DetectParams holds the stages' ones).
CLASSES = (DetectParams, ForegroundParams, InferenceParams, LabelParams, EstimateParams)
#: (class, path of field names, field) of every leaf field of every class above.
LEAVES = [(cls, path, f) for cls in CLASSES for path, _, f in leaf_fields(cls)]
IDS = [f"{cls.__name__}.{'.'.join(path)}" for cls, path, _ in LEAVES]

#: Anything a caller might pass: NaN, +-inf, huge and tiny numbers, bools, text, None.
ANY_VALUE = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(), st.just(10**400), st.booleans(),
    st.none(), st.text(max_size=8), st.sampled_from(["auto", "network", "analytic", "off"]),
)


def _set(obj, path: tuple[str, ...], value):
    """A copy of ``obj`` with the (nested) field at ``path`` set to ``value``, unchecked."""
    if len(path) == 1:
        return dataclasses.replace(obj, **{path[0]: value})
    return dataclasses.replace(obj, **{path[0]: _set(getattr(obj, path[0]), path[1:], value)})


def _owner_kind(cls: type, path: tuple[str, ...]) -> tuple[type, bool]:
    """(value type, None allowed) of the leaf field at ``path``."""
    owner = cls
    for part in path[:-1]:
        owner = field_types(owner)[part][0]
    return field_types(owner)[path[-1]]


@pytest.mark.parametrize("cls", CLASSES)
def test_every_field_is_declared_and_the_defaults_are_valid(cls):
    cls().validate()
    for path, owner, f in leaf_fields(cls):
        spec = spec_of(f)
        assert spec is not None and spec.help, f"{owner.__name__}.{f.name} has no declaration"


def test_field_names_are_unique_across_the_stages():
    """``DetectParams().replace(name=...)`` and ``detect(**kw)`` are unambiguous."""
    names = [path[-1] for path, _, _ in leaf_fields(DetectParams)]
    assert len(names) == len(set(names))


@pytest.mark.parametrize("cls, path, f", LEAVES, ids=IDS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nan_and_inf_are_refused_in_every_field(cls, path, f, bad):
    """Non-finite numbers never pass, whatever the field's type; the error names the field."""
    with pytest.raises(StudioError) as err:
        _set(cls(), path, bad).validate()  # T_base_camera is checked on construction
    assert err.value.field == path[-1]


@pytest.mark.parametrize("cls, path, f", LEAVES, ids=IDS)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(value=ANY_VALUE)
def test_any_value_in_any_field_is_a_studio_error_or_valid(cls, path, f, value):
    """validate() raises StudioError (never another exception) or accepts a value that fits the
    field's type, range and choices."""
    kind, optional = _owner_kind(cls, path)
    try:
        obj = _set(cls(), path, value)  # T_base_camera is checked on construction
        obj.validate()
    except StudioError as exc:
        assert exc.field is not None
        return
    spec = spec_of(f)
    if value is None:
        assert optional
        return
    if kind in (int, float):
        assert not isinstance(value, bool) and math.isfinite(value)
        assert kind is float or isinstance(value, int)
        assert spec.lo is None or value >= spec.lo
        assert spec.hi is None or value <= spec.hi
        assert spec.above is None or value > spec.above
    if kind is bool:
        assert isinstance(value, bool)
    if spec.choices is not None:
        assert value in spec.choices


@pytest.mark.parametrize("kw, field", [
    ({"smooth_mm": math.nan}, "smooth_mm"), ({"top_k": math.nan}, "top_k"),
    ({"split_mm": math.nan}, "split_mm"), ({"top_k": 2.5}, "top_k"),
    ({"rotation_step_deg": math.inf}, "rotation_step_deg"), ({"quality": "magic"}, "quality"),
    ({"outlier_window_px": 4}, "outlier_window_px"), ({"min_depth_m": 20.0}, "min_depth_m"),
])
def test_detect_refuses_bad_values_before_any_work(kw, field):
    """``studio.detect(..., smooth_mm=nan)`` used to return grasps; top_k / split_mm = nan used
    to escape as a bare ValueError from the clustering."""
    with pytest.raises(StudioError) as err:
        studio.detect(box_scene(), **kw)
    assert err.value.field == field


def test_other_sources_validate_their_parameters_when_built():
    with pytest.raises(StudioError, match="erode_px"):
        AnalyticQuality(ForegroundParams(erode_px=-1))
    with pytest.raises(StudioError, match="min_side_px"):
        InferenceParams(min_side_px=2000, max_side_px=1000).validate()
    with pytest.raises(StudioError, match="w_std/w_dist"):
        LabelParams(w_std=0.0, w_dist=0.0).validate()


_DETECT_LEAVES = [(p, f) for p, _, f in leaf_fields(DetectParams)
                  if p[-1] not in ("checkpoint", "workspace_file", "T_base_camera")]


def _in_range(f: dataclasses.Field, kind: type) -> st.SearchStrategy:
    """Values a field accepts: its choices, or numbers across its declared range."""
    spec = spec_of(f)
    if spec.choices is not None:
        return st.sampled_from(spec.choices)
    if kind is bool:
        return st.booleans()
    lo = spec.lo if spec.lo is not None else (spec.above or 0.0)
    hi = spec.hi if spec.hi is not None else lo + 1e3
    if kind is int:
        return st.integers(int(math.ceil(lo)), int(min(hi, lo + 200)))
    return st.floats(lo, hi, exclude_min=spec.above is not None)


@st.composite
def _one_field(draw):
    """(field name, value): an in-range value or an arbitrary one, for one field of detect."""
    path, f = draw(st.sampled_from(_DETECT_LEAVES))
    kind, _ = _owner_kind(DetectParams, path)
    return path[-1], draw(st.one_of(_in_range(f, kind), ANY_VALUE))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(item=_one_field())
def test_detect_end_to_end_gives_grasps_or_a_studio_error(item):
    """Through the whole pipeline on a small scene: any value of any field ends in a Detection
    or a StudioError, never another exception (the analytic Q keeps each run short)."""
    name, value = item
    kw = {"quality": "analytic", "rotation_step_deg": 30.0, name: value}
    if name == "quality":
        kw["quality"] = "analytic" if value == "network" else value  # network: its own tests
    try:
        det = studio.detect(box_scene(h=60, w=80, box=(20, 40, 25, 55), f=100.0), **kw)
    except StudioError:
        return
    assert all(math.isfinite(g.score) for g in det.grasps)


def test_cli_flags_come_from_the_declarations():
    """Defaults, types, choices and help of a flag are the field's; the values go back by name."""
    p = argparse.ArgumentParser()
    names = ("top_k", "quality", "per_cup", "collision_check", "px_per_mm", "max_side_px")
    add_param_flags(p, DetectParams, names, defaults={"max_side_px": 640})
    args = p.parse_args([])
    assert param_values(args, names) == {"top_k": 20, "quality": "auto", "per_cup": False,
                                         "collision_check": True, "px_per_mm": None,
                                         "max_side_px": 640}
    args = p.parse_args(["--top", "5", "--per-cup", "--no-collision", "--px-per-mm", "nan",
                         "--quality", "analytic"])
    params = DetectParams().replace(**param_values(args, names))
    assert params.poses.top_k == 5 and params.match.per_cup and not params.collision.collision_check
    with pytest.raises(StudioError, match="px_per_mm"):
        params.validate()
    with pytest.raises(SystemExit):
        p.parse_args(["--quality", "magic"])
    text = p.format_help()
    assert "number of grasps returned" in text and "(default 20)" in text


def test_nested_match_params_keep_the_flat_python_api():
    """DetectParams nests MatchParams; its fields are still set and read by their own names."""
    p = DetectParams().replace(edge_sigma=0.3, px_per_mm=1.5)
    assert p.match == MatchParams(px_per_mm=1.5, edge_sigma=0.3)
    assert p.edge_sigma == 0.3 and p.top_k == 20
    with pytest.raises(AttributeError):
        p.not_a_field
    assert isinstance(p, Params)
    with pytest.raises(StudioError, match="image scale"):
        MatchParams().scale
