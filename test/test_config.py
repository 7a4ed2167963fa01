"""Typed config loading: defaults, partial overrides, and one-line errors naming key and value."""

from dataclasses import dataclass

import pytest

from gp3_ros.core.config import flatten, from_dict, load_config, param, section, unflatten
from gp3_ros.core.errors import ConfigError


@dataclass
class Inner:
    wheelbase: float = param(2.9, "m", lo=0.5, hi=10.0)
    mode: str = param("a", "mode", choices=["a", "b"])


@dataclass
class Outer:
    steps: int = param(10, "n", lo=1)
    inner: Inner = section(Inner, "inner section")
    names: list = param(["x"], "names")


def test_defaults_and_partial_override(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("inner:\n  wheelbase: 3\n")
    cfg = load_config(Outer, f, "unused.yaml")
    assert cfg.inner.wheelbase == 3.0 and isinstance(cfg.inner.wheelbase, float)
    assert cfg.steps == 10 and cfg.inner.mode == "a" and cfg.names == ["x"]


@pytest.mark.parametrize("data,fragment", [
    ({"inner": {"wheelbase": -1}}, "inner.wheelbase = -1.0 is out of range [0.5, 10.0]"),
    ({"inner": {"mode": "c"}}, "inner.mode = 'c' must be one of ['a', 'b']"),
    ({"steps": 1.5}, "steps = 1.5 must be an integer"),
    ({"steps": True}, "steps = True must be an integer"),
    ({"inner": {"wheelbse": 2}}, "inner.wheelbse is not a known parameter"),
    ({"inner": 3}, "inner = 3 must be a mapping"),
])
def test_errors_name_key_and_value(data, fragment):
    with pytest.raises(ConfigError) as e:
        from_dict(Outer, data)
    assert fragment in str(e.value)
    assert "\n" not in str(e.value)


def test_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("steps: [1, 2\n")
    with pytest.raises(ConfigError, match="bad.yaml: malformed YAML"):
        load_config(Outer, bad, "x.yaml")
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(Outer, tmp_path / "missing.yaml", "x.yaml")
    out = tmp_path / "range.yaml"
    out.write_text("steps: 0\n")
    with pytest.raises(ConfigError, match=r"range.yaml: steps = 0 is out of range"):
        load_config(Outer, out, "x.yaml")


def test_flatten_roundtrip_for_ros_parameters():
    flat = flatten(Outer())
    assert flat["inner.wheelbase"] == (2.9, "m")
    values = {k: v for k, (v, _) in flat.items()}
    assert from_dict(Outer, unflatten(values)) == Outer()


@dataclass
class WithOptional:
    limit: float | None = param(None, "optional limit", lo=0.0)


def test_optional_fields_are_validated():
    assert from_dict(WithOptional, {"limit": None}).limit is None
    assert from_dict(WithOptional, {"limit": 2}).limit == 2.0
    with pytest.raises(ConfigError, match="limit = 'x' must be a number"):
        from_dict(WithOptional, {"limit": "x"})
    with pytest.raises(ConfigError, match="out of range"):
        from_dict(WithOptional, {"limit": -1})
