"""Terrain draws: seeds of training, selection and evaluation in disjoint blocks, drawn instances that differ,
the features an episode got past, and evaluation with each episode on its own draw."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from modbot.cli import main
from modbot.compare import compare
from modbot.design.design import Design
from modbot.evaluate import breadth, episode_terrain_seeds, evaluate
from modbot.terrain import TerrainError, load_terrain_spec, make_terrain, parse_terrain_spec
from modbot.terrain.draws import DRAW_BASE, PURPOSES, STREAM_SIZE, draw_seed, is_draw, purpose_of


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(PURPOSES), st.integers(-10**9, 10**9), st.integers(0, STREAM_SIZE - 1),
       st.sampled_from(PURPOSES), st.integers(-10**9, 10**9), st.integers(0, STREAM_SIZE - 1))
def test_draws_of_different_purposes_never_share_a_seed(p1, s1, i1, p2, s2, i2):
    a, b = draw_seed(p1, s1, i1), draw_seed(p2, s2, i2)
    assert purpose_of(a) == p1 and purpose_of(b) == p2
    if p1 != p2:
        assert a != b
    assert a >= DRAW_BASE and is_draw(a)


def test_fixed_seeds_are_no_draw_and_bad_indices_are_refused():
    assert purpose_of(0) is None and purpose_of(12345) is None and not is_draw(DRAW_BASE - 1)
    with pytest.raises(ValueError, match="index"):
        draw_seed("eval", 0, STREAM_SIZE)
    with pytest.raises(ValueError, match="purpose"):
        draw_seed("test", 0, 0)


def test_a_fixed_instance_is_unchanged_and_draws_differ_in_risers_and_start():
    spec = load_terrain_spec("stairs")
    assert spec.start_jitter > 0
    fixed = make_terrain("stairs", 10.0, 0)
    assert fixed.boxes[0, 0] == spec.start_x  # the paper protocol's instance keeps its first riser at start_x
    starts, risers = set(), set()
    for k in range(8):
        t = make_terrain("stairs", 10.0, draw_seed("eval", 0, k))
        assert spec.start_x <= t.boxes[0, 0] <= spec.start_x + spec.start_jitter
        assert np.allclose(np.diff(t.boxes[:, 0]), spec.tread)
        starts.add(round(float(t.boxes[0, 0]), 6))
        risers.add(round(float(t.boxes[0, 5]), 6))
    assert len(starts) == 8 and len(risers) == 8
    again = make_terrain("stairs", 10.0, draw_seed("eval", 0, 3))
    assert np.array_equal(again.boxes, make_terrain("stairs", 10.0, draw_seed("eval", 0, 3)).boxes)


def test_a_start_jitter_past_the_terrain_end_is_refused():
    with pytest.raises(TerrainError, match="start_jitter"):
        parse_terrain_spec({"name": "x", "type": "stairs", "tread": 0.3, "steps": 3, "start_x": 1.0,
                            "length_x": 4.0, "x_min": -2.0, "start_jitter": 1.5})


def test_features_passed_counts_risers_blocks_and_staggered_steps():
    stairs = make_terrain("stairs", 10.0, 0)  # risers at 1.0, 1.35, 1.7, ...
    assert stairs.features_passed(0.0, 0.99) == 0
    assert stairs.features_passed(0.0, 1.01) == 1
    assert stairs.features_passed(0.0, 1.36) == 2
    assert stairs.features_passed(0.0, -0.5) == 0
    curbs = make_terrain("curbs", 10.0, 0)  # blocks [1.0, 1.3], [2.2, 2.5], ...: past a block = past its back
    assert curbs.features_passed(0.0, 1.2) == 0 and curbs.features_passed(0.0, 1.31) == 1
    assert curbs.features_passed(0.0, 2.6) == 2
    staggered = make_terrain("staggered", 10.0, 0)  # left risers at 1.0, 1.7, ...; right ones 0.35 later
    assert staggered.features_passed(0.0, 1.2) == 0 and staggered.features_passed(0.0, 1.36) == 1
    assert make_terrain("flat", 0.0, 0).features_passed(0.0, 5.0) == 0


def test_evaluation_draws_come_from_the_evaluation_block_only_and_pair_designs_and_controllers():
    seeds = episode_terrain_seeds(3, 4, "episode")
    assert len(set(seeds)) == 4 and all(purpose_of(s) == "eval" for s in seeds)
    assert episode_terrain_seeds(3, 4, "fixed") == [3, 3, 3, 3]
    designs = [Design.from_string("lwllwl"), Design.from_string("wlllwl")]
    rows = evaluate("zero", designs, ["stairs"], [10.0], episodes=2, steps=6, seed=1, workers=1, progress=False,
                    terrain_draw="episode")
    rows += evaluate("tripod", designs, ["stairs"], [10.0], episodes=2, steps=6, seed=1, workers=1,
                     progress=False, terrain_draw="episode")
    for r in rows:
        assert r["terrain_draw"] == "episode" and r["terrain_seeds"] == episode_terrain_seeds(1, 2, "episode")
        assert len(r["passed"]) == 2 and r["passed_mean"] == np.mean(r["passed"])
    with pytest.raises(ValueError, match="terrain draw"):
        evaluate("zero", designs, ["flat"], [0.0], episodes=1, steps=2, workers=1, progress=False,
                 terrain_draw="iteration")


def test_an_episode_that_climbs_counts_its_risers():
    [row] = evaluate("tripod", [Design.from_string("llllll")], ["stairs"], [4.0], episodes=1, steps=120, workers=1,
                     progress=False)
    # the hexapod's tripod gait walks past the first risers (1.0 m, 1.35 m, ...) in 10 s; it starts within a few
    # cm of x = 0, so its count is that of the risers short of its distance
    edges = make_terrain("stairs", 4.0, 0).feature_edges
    distance = row["distances"][0]
    assert distance > 1.0 and row["passed"][0] >= 1
    assert np.count_nonzero(edges < distance - 0.05) <= row["passed"][0] <= np.count_nonzero(edges < distance + 0.05)


def test_breadth_is_the_share_of_designs_where_the_controller_goes_at_least_as_far():
    def row(ctl, design, mean, terrain="stairs", h=10.0):
        return {"controller": ctl, "design": design, "terrain": terrain, "height_cm": h, "mean": mean}
    rows = [row("p", "a", 2.0), row("b", "a", 1.0), row("p", "c", 1.0), row("b", "c", 1.0),
            row("p", "d", 0.5), row("b", "d", 1.5), row("p", "a", 0.1, "curbs"), row("b", "a", 0.2, "curbs")]
    stairs, curbs = breadth(rows, "p", "b")
    assert (stairs["terrain"], stairs["designs"], stairs["ahead"]) == ("stairs", 3, 2)
    assert stairs["share"] == pytest.approx(2 / 3) and stairs["designs_behind"] == ["d"]
    assert (curbs["ahead"], curbs["share"]) == (0, 0.0)


def test_eval_breadth_runs_the_baseline_beside_and_writes_both(tmp_path, capsys):
    out = tmp_path / "breadth.json"
    assert main(["eval", "--controller", "zero", "--design", "lwllwl", "--design", "wlllwl", "--terrain", "flat",
                 "--height-cm", "0", "--episodes", "1", "--steps", "24", "--workers", "1", "--quiet",
                 "--terrain-draw", "episode", "--breadth", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "breadth flat 0 cm: zero at least as far as tripod on 0 of 2 designs (0%)" in printed
    data = json.loads(out.read_text())
    assert data["baseline"] == "tripod" and data["terrain_draw"] == "episode"
    assert sorted({r["controller"] for r in data["rows"]}) == ["tripod", "zero"]
    assert data["breadth"][0]["designs_behind"] == ["lwllwl", "wlllwl"]
    assert main(["eval", "--controller", "tripod", "--design", "lwllwl", "--terrain", "flat", "--breadth"]) == 2
    assert "--breadth tripod" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["eval", "--controller", "zero", "--design", "lwllwl", "--terrain", "flat", "--terrain-draw", "often"])
    assert exit_info.value.code == 2


def test_compare_records_its_draw_and_breadth_and_refuses_a_baseline_of_another_draw(tmp_path):
    seen, unseen = [Design.from_string("lwllwl")], [Design.from_string("wlllwl")]
    args = (seen, unseen, ["flat"], ["curbs"], [2.0])
    result = compare("zero", "tripod", *args, episodes=1, steps=12, workers=1, progress=False,
                     terrain_draw="episode")
    assert result["terrain_draw"] == "episode"
    assert {(b["group"], b["terrain"]) for b in result["breadth"]} == {
        ("seen", "flat"), ("seen", "curbs"), ("unseen", "flat"), ("unseen", "curbs")}
    assert all(r["baseline_passed"] is not None for r in result["table"])
    earlier = tmp_path / "earlier.json"
    earlier.write_text(json.dumps(result))
    with pytest.raises(ValueError, match="its terrain_draw is 'episode'"):
        compare("zero", "tripod", *args, episodes=1, steps=12, workers=1, progress=False, baseline_from=earlier)
