"""The Table-1 comparison: two controllers over seen/unseen design and terrain groups, and its command line."""

import json

import pytest

from modbot.cli import main
from modbot.compare import compare, format_markdown
from modbot.design.design import Design


def test_groups_average_their_own_cells_and_rank_the_controllers():
    seen, unseen = [Design.from_string("lwllwl")], [Design.from_string("wlllwl")]
    result = compare("zero", "tripod", seen, unseen, ["flat"], ["curbs"], [2.0], episodes=2, steps=24, workers=1,
                     progress=False)
    assert len(result["cells"]) == 2 * 2 * 2  # controllers × designs × terrains
    table = result["table"]
    assert [(r["designs"], r["terrains"]) for r in table] == [("seen", "seen"), ("unseen", "seen"),
                                                              ("seen", "unseen"), ("unseen", "unseen")]
    for row in table:
        cells = [c for c in result["cells"] if c["controller"] == "tripod" and c["design"] in row["design_names"]
                 and c["terrain"] in row["terrain_names"]]
        assert row["baseline"] == pytest.approx(sum(sum(c["distances"]) for c in cells) / (2 * len(cells)))
        assert row["baseline"] > 0.2 > abs(row["controller"])  # the tripod walks, zero action stands
        assert row["ratio"] == pytest.approx(row["controller"] / row["baseline"])
        assert 0 <= row["baseline_end_abs_yaw"] < 0.2  # the tripod steers by its yaw
    text = format_markdown(result)
    assert text.count("\n") == 1 + len(table) and "| seen (lwllwl) | unseen (curbs) | 2 cm |" in text


def test_command_writes_json_and_rejects_unknown_terrains(tmp_path, capsys):
    out = tmp_path / "table.json"
    assert main(["compare", "--controller", "zero", "--seen-design", "lwllwl", "--unseen-design", "wlllwl",
                 "--seen-terrain", "flat", "--unseen-terrain", "curbs", "--height-cm", "2", "--episodes", "1",
                 "--steps", "4", "--workers", "1", "--quiet", "--out", str(out)]) == 0
    assert len(json.loads(out.read_text())["table"]) == 4
    assert main(["compare", "--controller", "zero", "--seen-terrain", "lava"]) == 2
    assert "lava" in capsys.readouterr().err


def test_baseline_cells_from_an_earlier_comparison_match_a_rerun_and_a_different_protocol_is_refused(tmp_path,
                                                                                                       capsys):
    seen, unseen = [Design.from_string("lwllwl")], [Design.from_string("wlllwl")]
    args = (seen, unseen, ["flat"], ["curbs"], [2.0])
    first = compare("zero", "tripod", *args, episodes=1, steps=12, workers=1, progress=False)
    earlier = tmp_path / "earlier.json"
    earlier.write_text(json.dumps(first))
    again = compare("zero", "tripod", *args, episodes=1, steps=12, workers=1, progress=False,
                    baseline_from=earlier)
    assert [r["baseline"] for r in again["table"]] == [r["baseline"] for r in first["table"]]
    for cell in first["cells"]:
        del cell["end_abs_yaw"]  # a file from before the heading error was measured still serves
    earlier.write_text(json.dumps(first))
    older = compare("zero", "tripod", *args, episodes=1, steps=12, workers=1, progress=False, baseline_from=earlier)
    assert older["table"][0]["baseline_end_abs_yaw"] is None and "/ – |" in format_markdown(older)
    with pytest.raises(ValueError, match="its steps is 12, this comparison's is 24"):
        compare("zero", "tripod", *args, episodes=1, steps=24, workers=1, progress=False, baseline_from=earlier)
    with pytest.raises(ValueError, match="no tripod cell for design llllll"):
        compare("zero", "tripod", [Design.from_string("llllll")], unseen, ["flat"], ["curbs"], [2.0], episodes=1,
                steps=12, workers=1, progress=False, baseline_from=earlier)
    assert main(["compare", "--controller", "zero", "--seen-design", "lwllwl", "--unseen-design", "wlllwl",
                 "--seen-terrain", "flat", "--unseen-terrain", "curbs", "--height-cm", "2", "--episodes", "1",
                 "--steps", "12", "--seed", "3", "--workers", "1", "--quiet", "--baseline-from", str(earlier)]) == 2
    assert "its seed is 0, this comparison's is 3" in capsys.readouterr().err
