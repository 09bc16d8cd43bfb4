"""Broad training: a draw of the training designs per iteration, fresh terrain instances per iteration, and the
wide preset that combines them at the paper preset's cost per iteration."""

import csv
from collections import Counter

import pytest
import torch
from training_runs import run_keeping_snapshot

from modbot.design.design import Design
from modbot.design.library import groups, resolve_all
from modbot.terrain.draws import purpose_of
from modbot.train.config import ConfigError, CurriculumConfig, load_config, resume_config
from modbot.train.curriculum import Curriculum
from modbot.train.trainer import Trainer, drawn_designs


def test_each_design_comes_up_once_per_pass_and_a_draw_depends_on_seed_and_iteration_only():
    designs = resolve_all(["wide"])
    per_pass = len(designs) // 3
    counts = Counter(d.to_string() for i in range(1, 2 * per_pass + 1) for d in drawn_designs(designs, 3, 2, i))
    assert set(counts) == {d.to_string() for d in designs} and set(counts.values()) == {2}
    for i in (1, 7, 40):
        draw = drawn_designs(designs, 3, 2, i)
        assert len({d.to_string() for d in draw}) == 3 and draw == drawn_designs(designs, 3, 2, i)
    assert drawn_designs(designs, 3, 2, 1) != drawn_designs(designs, 3, 3, 1)
    assert drawn_designs(designs, None, 2, 5) == designs
    odd = resolve_all(["train"]) + [Design.from_string("llllll")]  # 4 designs, 3 a draw: passes overlap
    assert all(len({d.to_string() for d in drawn_designs(odd, 3, 0, i)}) == 3 for i in range(1, 9))


def test_the_curriculum_of_a_draw_rises_for_every_design_together():
    curriculum = Curriculum(CurriculumConfig(threshold_m=1.0, allowed_lagging=1, max_cm=4.0), list("abcde"))
    assert curriculum.update_together({"a": 0.5, "b": 0.5, "c": 2.0}) == []
    assert curriculum.update_together({"d": 0.5, "e": 2.0, "a": 2.0}) == list("abcde")
    assert set(curriculum.levels.values()) == {1}
    curriculum.update_together({"b": 3.0, "c": 3.0})
    assert curriculum.update_together({"b": 3.0, "c": 3.0}) == []  # at the 4 cm ceiling
    assert set(curriculum.levels.values()) == {2}
    with pytest.raises(ValueError, match="unknown design z"):
        curriculum.update_together({"z": 1.0})


def test_a_draw_smaller_than_the_lagging_designs_or_larger_than_the_group_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="allowed_lagging"):
        load_config("smoke", {"designs_per_iteration": 1, "curriculum": {"allowed_lagging": 1}})
    with pytest.raises(ConfigError, match="designs_per_iteration 4 exceeds the 3"):
        Trainer(load_config("smoke", {"designs": ["train"], "designs_per_iteration": 4}), tmp_path / "r",
                progress=False)


def test_the_wide_preset_trains_on_group_wide_only_at_the_paper_presets_cost_per_iteration():
    wide, paper = load_config("wide"), load_config("paper")
    designs = {d.to_string() for d in resolve_all(wide.designs)}
    assert designs == set(groups()["wide"]) and len(designs) == 54
    assert not designs & set(groups()["fourleg-unseen"])  # where zero-shot transfer is measured
    assert wide.designs_per_iteration == len(resolve_all(paper.designs))
    assert wide.terrain_draw == "iteration" and paper.terrain_draw == "fixed"
    for field in ("terrains", "policy_steps", "model_steps_first", "eval_episodes", "eval_steps", "select_top",
                  "select_height_cm", "policy", "dynamics", "policy_opt", "model", "curriculum", "reward"):
        assert getattr(wide, field) == getattr(paper, field), field
    for field in ("policy_episodes", "noisy_episodes", "policy_steps", "start_states_per_design"):
        assert getattr(wide.data, field) == getattr(paper.data, field), field
    # the final selection: as many episodes as the paper's (candidates x designs x episodes)
    assert wide.select_design_draw * wide.select_episodes == len(resolve_all(paper.designs)) * paper.select_episodes


def _draw_run_config(**extra):
    return load_config("smoke", {"designs": ["lwllwl", "wllllw", "llllll"], "designs_per_iteration": 2,
                                 "terrain_draw": "iteration", "iterations": 2, "workers": 1, "torch_threads": 1,
                                 "select_top": 2, "select_design_draw": 2, "select_episodes": 2,
                                 "data": {"initial_episodes": 2, "initial_steps": 20, "policy_steps": 20},
                                 "eval_steps": 20, "model_steps_first": 20, "model": {"steps": 10, "eval_every": 5},
                                 "policy_steps": 6, "policy_opt": {"validate_every": 3}, **extra})


@pytest.fixture
def at_level_one(monkeypatch):
    """Start every design on the 2 cm level, so that a tiny run trains on stairs rather than flat ground."""
    post_init = Curriculum.__post_init__

    def start_at_2cm(self):
        post_init(self)
        self.levels = {d: 1 for d in self.designs}
    monkeypatch.setattr(Curriculum, "__post_init__", start_at_2cm)


@pytest.mark.slow
def test_a_draw_run_simulates_its_draws_on_fresh_training_instances_and_selects_on_selection_draws(tmp_path,
                                                                                                  at_level_one):
    trainer = Trainer(_draw_run_config(), tmp_path / "run", progress=False)
    seen = []
    simulate = trainer._simulate

    def spy(jobs, desc):
        seen.extend((desc.split(" ")[-1] if desc.startswith("it ") else desc.split(":")[0], trainer.iteration, j)
                    for j in jobs)
        return simulate(jobs, desc)
    trainer._simulate = spy
    trainer.run()
    on_stairs = [(phase, it, j) for phase, it, j in seen if j.height_cm > 0]
    assert {phase for phase, _, _ in on_stairs} == {"eval", "data", "select"}
    for phase, _, job in on_stairs:  # never a fixed instance, never an evaluation draw
        assert purpose_of(job.terrain_seed) == ("select" if phase == "select" else "train"), phase
    per_iteration = {it: {j.terrain_seed for p, i, j in on_stairs if i == it and p != "select"} for it in (1, 2)}
    assert all(len(s) == 1 for s in per_iteration.values()) and per_iteration[1] != per_iteration[2]
    assert len({j.terrain_seed for p, _, j in on_stairs if p == "select"}) == 2  # one per selection episode
    drawn = {it: {j.design for p, i, j in seen if i == it and p in ("eval", "data")} for it in (1, 2)}
    assert all(len(d) == 2 for d in drawn.values())
    assert drawn == {it: {d.to_string() for d in drawn_designs(trainer.designs, 2, 0, it)} for it in (1, 2)}
    assert {j.design for p, _, j in seen if p == "random data"} == {"lwllwl", "wllllw", "llllll"}
    rows = list(csv.DictReader(open(tmp_path / "run" / "metrics.csv")))
    assert [set(r["designs_drawn"].split()) for r in rows] == [drawn[1], drawn[2]]


@pytest.mark.slow
def test_a_fixed_run_keeps_one_instance_at_the_run_seed(tmp_path, at_level_one):
    config = _draw_run_config(terrain_draw="fixed", designs_per_iteration=None, seed=5, select_design_draw=None)
    trainer = Trainer(config, tmp_path / "run", progress=False)
    seeds = []
    simulate = trainer._simulate
    trainer._simulate = lambda jobs, desc: seeds.extend(j.terrain_seed for j in jobs) or simulate(jobs, desc)
    trainer.run()
    assert set(seeds) == {5}


@pytest.mark.slow
def test_a_draw_run_stopped_after_an_iteration_and_resumed_logs_what_an_unstopped_run_logs(tmp_path, at_level_one):
    config = _draw_run_config(select_top=0)
    reference, snapshot = tmp_path / "reference", tmp_path / "after-iteration-1"
    run_keeping_snapshot(config, reference, snapshot)

    def figures(run_dir):
        return [{k: v for k, v in r.items() if not k.startswith("seconds")}
                for r in csv.DictReader(open(run_dir / "metrics.csv"))]
    saved = torch.load(snapshot / "run-state.pt", weights_only=True)
    assert any(purpose_of(e[2]) == "train" for e in saved["envs"])  # the instances are part of the run state
    Trainer(resume_config(snapshot), snapshot, resume=True, progress=False).run()
    assert figures(snapshot) == figures(reference)


def test_the_sweep_files_wide_arm_is_the_wide_preset():
    from modbot.paths import home
    from modbot.sweep.spec import build_spec, read_sweep_file

    spec = build_spec(read_sweep_file(home() / "results" / "broad" / "wide-vs-paper.yaml"))
    assert [a.name for a in spec.arms] == ["paper", "wide"] and spec.seeds == [0, 1, 2, 3, 4]
    assert spec.eval.terrain_draw == "episode" and spec.eval.extra_designs == ["fourleg-unseen"]
    for arm, preset in (("paper", "paper"), ("wide", "wide")):
        trial = spec.trial_config(arm, 2).model_dump()
        expected = load_config(preset).model_dump()
        assert {k: v for k, v in trial.items() if k != "name"} == {k: v for k, v in expected.items() if k != "name"}


def test_the_further_arms_of_the_paper_recipe_build():
    from modbot.paths import home
    from modbot.sweep.spec import build_spec, read_sweep_file

    spec = build_spec(read_sweep_file(home() / "results" / "broad" / "climb-arms.yaml"))
    assert spec.arms[0].name == "paper" and len(spec.arms) - 1 <= 6
    paper = spec.trial_config("paper", 0)
    assert spec.trial_config("paper-horizon-24", 0).policy_opt.horizon == 24 == 2 * paper.policy_opt.horizon
    assert spec.trial_config("paper-stance-0.05", 0).reward.stance == 0.05 == paper.reward.stance / 4


def test_the_tripod_data_arm_builds_and_reuses_the_first_comparisons_paper_trials():
    from modbot.paths import home
    from modbot.sweep.reuse import find_reusable
    from modbot.sweep.spec import build_spec, read_sweep_file, trial_dir

    fields = read_sweep_file(home() / "results" / "broad" / "climb-data.yaml")
    spec = build_spec(fields)
    assert [a.name for a in spec.arms] == ["paper", "paper-tripod-data"] and spec.decide is not None
    paper, arm = spec.trial_config("paper", 0), spec.trial_config("paper-tripod-data", 0)
    assert arm.data.tripod_episodes == 2 and paper.data.tripod_episodes == 0
    assert arm.model_copy(update={"name": paper.name, "data": paper.data}) == paper  # nothing else differs
    first = home() / fields["reuse"][0]
    assert find_reusable(spec, "paper", 0, [first]) == trial_dir(first, "paper", 0)
    assert find_reusable(spec, "paper-tripod-data", 0, [first]) is None
