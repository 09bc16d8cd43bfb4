"""Random input to the parsers of designs, design JSON and ``--set`` values: a result or the project's own clean
error (``DesignError`` / ``ConfigError``), never another exception."""

import json

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from modbot.design.design import Design, DesignError
from modbot.design.library import resolve
from modbot.train.cli import parse_overrides
from modbot.train.config import ConfigError, load_config

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

json_values = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                           lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                                        max_size=4),
                           max_leaves=20)
design_like = st.fixed_dictionaries({}, optional={
    "name": st.text(max_size=70) | st.integers(),
    "ports": st.dictionaries(st.sampled_from(["1", "2", "3", "6", "7", "0", "x", "-1"]),
                             st.sampled_from(["leg", "wheel", "empty", "none", None, "LEG", 3]), max_size=7)
    | st.text(alphabet="lwnx", max_size=8),
    "description": st.text(max_size=20),
    "extra": st.integers()})


@FUZZ
@given(st.text(max_size=12) | st.text(alphabet="lwnLWN x/.", max_size=8))
@example("/\x00")  # a path the operating system refuses outright
def test_design_strings_and_names(text):
    for parse in (Design.from_string, resolve):
        try:
            designs = parse(text)
        except DesignError:
            continue
        for design in designs if isinstance(designs, list) else [designs]:
            assert len(design.ports) == 6 and any(design.ports)


@FUZZ
@given(json_values | design_like)
def test_design_json(value):
    text = json.dumps(value)
    try:
        design = Design.from_json(text)
    except DesignError:
        return
    assert Design.from_json(design.to_json()).ports == design.ports


@FUZZ
@given(st.text(max_size=30))
def test_design_json_text(text):
    try:
        Design.from_json(text)
    except DesignError:
        pass


def test_deeply_nested_design_json_is_a_clean_error():
    for depth in (5_000, 20_000):  # past Python's recursion limit, within the size a design file may have
        text = "[" * depth + "]" * depth
        try:
            Design.from_json(text, source="deep.json")
        except DesignError as err:
            assert "deep.json" in str(err)
        else:
            raise AssertionError("accepted")


fields = st.sampled_from(["iterations", "seed", "designs", "terrains", "model.lr", "model", "policy_opt.batch_size",
                          "data.max_transitions", "iterations.x", "curriculum.step_cm", "", "a..b", "name"])
values = st.text(max_size=12) | st.sampled_from(["true", "[lwllwl", "[moon]", "1e30", "-1", "{a: 1}", "null",
                                                 "[[[[", "3", "0.5", "[lwllwl, test]", "nan", "!!python/object x"])


@FUZZ
@given(st.lists(st.tuples(fields, values), max_size=3))
def test_set_values(items):
    try:
        config = load_config("smoke", parse_overrides([f"{k}={v}" for k, v in items]))
    except ConfigError:
        return
    assert config.iterations >= 1 and not isinstance(config.iterations, bool)
