"""Design graphs: parsing, round trips, the shipped library and every validation error."""

import json

import pytest

from modbot.design.design import Design, DesignError, check_name
from modbot.design.library import available, groups, resolve, resolve_all

SHIPPED = ["wllllw", "lwllwl", "llwwll", "wlllwl", "lwlwll", "llwllw", "llllll"]


@pytest.mark.parametrize("text", SHIPPED + ["lnlnwn", "nnnnnw"])
def test_port_string_round_trip(text):
    design = Design.from_string(text)
    assert design.to_string() == text
    again = Design.from_json(design.to_json())
    assert again.ports == design.ports
    assert again.to_string() == text


def test_graph_nodes_and_edges():
    design = Design.from_string("lwnnwl")
    assert [n.type for n in design.nodes] == ["body", "leg", "wheel", "wheel", "leg"]
    assert [n.port for n in design.nodes] == [0, 1, 2, 5, 6]
    assert design.edges == ((0, 1), (0, 2), (0, 3), (0, 4))
    assert design.num_joints == 3 + 2 + 2 + 3


def test_mirror_swaps_left_and_right():
    assert Design.from_string("wlllwl").mirrored().to_string() == "lwlllw"
    assert Design.from_string("lwllwl").mirrored().to_string() == "lwllwl"


def test_shipped_library_and_groups():
    names = available()
    assert set(SHIPPED) <= set(names)
    g = groups()
    assert g["train"] == ["wllllw", "lwllwl", "llwwll"]
    assert g["test"] == ["wlllwl", "lwlwll", "llwllw"]
    assert [d.to_string() for d in resolve("test")] == g["test"]
    assert [d.to_string() for d in resolve_all(["train", "lwllwl", "llllll"])] == g["train"] + ["llllll"]
    assert resolve("lnnnnl")[0].to_string() == "lnnnnl"


def test_json_file_loads(tmp_path):
    path = tmp_path / "mine.json"
    path.write_text(json.dumps({"name": "mine", "ports": {"1": "leg", "6": "wheel"}}))
    design = resolve(str(path))[0]
    assert design.to_string() == "lnnnnw" and design.name == "mine"


@pytest.mark.parametrize("text, fragment", [
    ('{"ports": {"1": "tentacle"}}', "unknown module type 'tentacle'"),
    ('{"ports": {"7": "leg"}}', "port 7 out of range"),
    ('{"ports": {"0": "leg"}}', "port 0 out of range"),
    ('{"ports": {"x": "leg"}}', "not a port number"),
    ('{"ports": {"1": "leg", "1": "wheel"}}', "port 1 given twice"),
    ('{"ports": {}}', "at least one leg or wheel"),
    ('{"ports": {"1": "leg"}, "colour": "red"}', "unknown field"),
    ('{"name": "a"}', "missing field 'ports'"),
    ('[1, 2]', "expected a JSON object"),
    ('{"name": "../etc", "ports": {"1": "leg"}}', "not a safe file name"),
])
def test_json_validation_errors(text, fragment):
    with pytest.raises(DesignError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        Design.from_json(text)


def test_malformed_json_reports_line_and_column():
    with pytest.raises(DesignError, match=r"line 3, column 5"):
        Design.from_json('{\n  "ports": {"1": "leg"},\n    oops\n}')


@pytest.mark.parametrize("text, fragment", [
    ("lll", "expected 6 letters"),
    ("llxlll", "port 3 has 'x'"),
    ("nnnnnn", "at least one leg or wheel"),
])
def test_port_string_errors(text, fragment):
    with pytest.raises(DesignError, match=fragment):
        Design.from_string(text)


def test_unknown_design_argument_lists_choices():
    with pytest.raises(DesignError, match="not a group .*train.*not a port string"):
        resolve("spider")


@pytest.mark.parametrize("name", ["a/b", "..", "", "x" * 65, "-lead", "sp ace"])
def test_unsafe_names_rejected(name):
    with pytest.raises(DesignError, match="not a safe file name"):
        check_name(name)


def test_with_port_edits_and_validates():
    design = Design.from_string("llllll").with_port(2, "wheel")
    assert design.to_string() == "lwllll"
    with pytest.raises(DesignError, match="out of range"):
        design.with_port(9, "leg")
    with pytest.raises(DesignError, match="at least one"):
        Design.from_string("lnnnnn").with_port(1, None)
