"""The static stability check, the gait family each design gets, and the baseline walking on designs of every
family."""

from __future__ import annotations

import math
import re

import numpy as np
import pybullet as pb
import pytest

from modbot.cli import main
from modbot.control.registry import make_controller
from modbot.control.tripod import CannotWalkError, TripodConfig, TripodController
from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.design import gait_plan
from modbot.design.gait_plan import DYNAMIC_TOLERANCE, MIN_MARGIN, plan_gait
from modbot.design.stability import check_design, format_report
from modbot.design.support import centre_of_mass, support_margin
from modbot.sim.rollout import run_episode
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain


def test_support_margin_inside_outside_and_degenerate():
    square = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    assert support_margin(square, np.array([0.0, 0.0])) == pytest.approx(1.0)
    assert support_margin(square, np.array([0.5, 0.0])) == pytest.approx(0.5)
    assert support_margin(square, np.array([3.0, 0.0])) == pytest.approx(-2.0)
    assert support_margin(square, np.array([2.0, 2.0])) == pytest.approx(-math.sqrt(2))
    # Two feet, or feet on one line, span no area: never positive, minus the distance to the segment.
    assert support_margin([(0, 0), (2, 0)], np.array([1.0, 0.0])) == pytest.approx(0.0)
    assert support_margin([(0, 0), (1, 0), (2, 0)], np.array([1.0, 0.5])) == pytest.approx(-0.5)
    assert support_margin([(0, 0)], np.array([0.0, 3.0])) == pytest.approx(-3.0)


@pytest.mark.parametrize("letters", ["llllll", "lwllwl", "lnllnl", "wnwnwn"])
def test_centre_of_mass_matches_the_simulated_robot(letters):
    """The catalog's lumped masses put the centre of mass where PyBullet's links do, standing at home."""
    design = Design.from_string(letters)
    with Simulator(design, make_terrain("flat", 0.0)) as sim:
        c, r = sim.client, sim.robot
        for j, q in zip(sim.joints, sim.standing):
            pb.resetJointState(r, j, float(q), physicsClientId=c)
        pb.resetBasePositionAndOrientation(r, (0, 0, 1), (0, 0, 0, 1), physicsClientId=c)
        total, moment = 0.0, np.zeros(3)
        links = [-1, *range(pb.getNumJoints(r, physicsClientId=c))]
        for link in links:
            mass = pb.getDynamicsInfo(r, link, physicsClientId=c)[0]
            pos = (pb.getBasePositionAndOrientation(r, physicsClientId=c)[0] if link == -1
                   else pb.getLinkState(r, link, physicsClientId=c)[0])
            total += mass
            moment += mass * np.array(pos)
    # PyBullet places the base's centre of mass (com_x ahead of the plate centre) at the base position.
    plate_centre = np.array([-CATALOG.body.com_x, 0.0])
    simulated = moment[:2] / total - plate_centre
    assert np.allclose(simulated, centre_of_mass(design), atol=0.005)


@pytest.mark.parametrize("letters, family", [
    ("llllll", "tripod"), ("lwllwl", "legs+wheels"), ("wllllw", "legs+wheels"), ("lnllnl", "trot"),
    ("llllln", "pentapod"), ("wwwwww", "drive"), ("wnwnwn", "drive"), ("lwnwln", "legs+wheels"),
])
def test_each_design_gets_its_family(letters, family):
    report = check_design(Design.from_string(letters))
    assert report.accepted and report.family == family
    assert report.standing_margin >= MIN_MARGIN
    for margin, vaults in zip(report.phase_margins, report.phase_vaults):
        assert margin >= -DYNAMIC_TOLERANCE or vaults


def test_pentapods_vault_over_the_middle_pair_or_take_a_shorter_stride():
    """Five legs with both middle legs: radial feet, the middle pair against the other three, the pair's line
    across the body carried over the centre of mass by the stroke; with a middle leg missing: the searched split,
    on the shorter, higher stride that the controller then walks."""
    for letters, groups in (("llllln", ((1, 3, 4), (2, 5))), ("nlllll", ((2, 5), (3, 4, 6))),
                            ("lllnll", ((1, 3, 6), (2, 5))), ("llnlll", ((1, 4, 6), (2, 5)))):
        plan = plan_gait(Design.from_string(letters))
        assert plan.family == "pentapod" and plan.groups == groups and not plan.hip_offsets
        pair = groups.index((2, 5))
        assert plan.phase_vaults[pair] and plan.phase_margins[pair] < -DYNAMIC_TOLERANCE  # accepted by vaulting
        assert plan.period is None
    for letters in ("llllnl", "lnllll"):
        design = Design.from_string(letters)
        plan = plan_gait(design)
        assert plan.family == "pentapod" and not any(plan.phase_vaults)
        assert (plan.period, plan.lift) == (gait_plan.PENTAPOD_PERIOD, gait_plan.PENTAPOD_LIFT)
        assert plan.stroke == pytest.approx(gait_plan.SPEED * gait_plan.PENTAPOD_PERIOD / 2)
        controller = TripodController(design)
        assert (controller.config.period, controller.config.lift) == (plan.period, plan.lift)
        # A caller's own timing wins over the plan's.
        assert TripodController(design, config=TripodConfig(period=1.0)).config.period == 1.0
    assert "vaulting over legs 2+5" in check_design(Design.from_string("llllln")).summary()
    # The vaulting test: a pair across the body that the stroke does not carry over the centre of mass fails.
    design = Design.from_string("llllln")
    com = centre_of_mass(design)
    assert gait_plan.vaults([2, 5], {}, np.zeros((0, 2)), com)
    assert not gait_plan.vaults([2, 5], {}, np.zeros((0, 2)), com - (0.05, 0.0))  # 9 cm behind: past the 7.5
    assert not gait_plan.vaults([1, 4], {}, np.zeros((0, 2)), com)  # a diagonal, not across
    assert not gait_plan.vaults([2, 5], {}, np.array([[0.3, 0.1]]), com)  # wheels: not two feet alone


def test_shipped_mixed_designs_keep_the_tripod_port_groups():
    """The four-leg/two-wheel designs of the shipped results walk as before: legs on odd ports against even."""
    for letters in ("wllllw", "lwllwl", "llwwll", "wlllwl", "lwlwll", "llwllw"):
        plan = plan_gait(Design.from_string(letters))
        assert plan.family == "legs+wheels" and plan.balance == "static" and not plan.hip_offsets
        assert all(p % 2 == 1 for p in plan.groups[0]) and all(p % 2 == 0 for p in plan.groups[1])
        # Their feet press below the wheels' contact height in stance; the heading loop stays the tripod's.
        assert plan.settings == gait_plan.DEEP_STANCE
        assert TripodController(Design.from_string(letters)).config.stance_depth == 0.01
    assert plan_gait(Design.from_string("llllll")).settings == ()  # the hexapod's tripod: unchanged
    assert plan_gait(Design.from_string("lwwwwl")).settings == ()  # two legs, four wheels: the wheels carry it
    searched = plan_gait(Design.from_string("nlwnnw"))
    assert searched.family == "legs+wheels" and dict(searched.settings)["yaw_gain"] == 3.0


@pytest.mark.parametrize("letters, fragment", [
    ("llnnnn", "cannot stand: 2 ground contact(s)"),
    ("wnnnnw", "cannot stand: 2 ground contact(s)"),
    ("wwwnnn", "cannot stand: the centre of mass is outside"),
    ("lnlnln", "no split of its 3 legs"),
    ("nlllln", "no split of its 4 legs"),
    ("nlwwwn", "no split of its leg into two alternating groups"),  # 5.9 cm outside: past the 5.7 cm
])
def test_designs_that_cannot_walk_say_why(letters, fragment):
    design = Design.from_string(letters)
    report = check_design(design)
    assert not report.accepted and report.family == "none"
    assert fragment in report.reason
    with pytest.raises(CannotWalkError, match=f"design {letters} cannot walk: .*{re.escape(fragment)}"):
        TripodController(design)
    # Through the registry (the studio, training): a controller that stands still and says why.
    controller = make_controller("tripod", design)
    assert controller.family == "none" and fragment in controller.reason
    assert not np.any(controller.act(np.zeros(12 + 6 * 6), None))


def test_designs_check_prints_margin_verdict_and_contacts(capsys):
    assert main(["designs", "--check", "lnllnl"]) == 0
    out = capsys.readouterr().out
    assert "design lnllnl: ACCEPTED" in out and "gait family: trot" in out
    assert "standing support margin: +" in out
    assert out.count(" leg   at x ") == 4
    assert main(["designs", "--check", "lnlnln"]) == 0
    assert "REJECTED — cannot walk" in capsys.readouterr().out
    assert main(["designs", "--check", "lxl"]) == 2


def test_eval_of_a_design_that_cannot_walk_is_a_one_line_error(capsys, tmp_path):
    out = tmp_path / "rows.json"
    code = main(["eval", "--controller", "tripod", "--design", "lnlnln", "--terrain", "flat", "--episodes", "1",
                 "--steps", "5", "--quiet", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert err.count("\n") == 1 and "lnlnln" in err and "cannot walk" in err


def test_format_report_lists_each_stance_phase():
    text = format_report(check_design(Design.from_string("lwllwl")))
    assert "legs 1+3 in stance" in text and "legs 4+6 in stance" in text
    assert "port 2 wheel" in text and "port 5 wheel" in text


PROTOCOL_STEPS = 200  # the evaluation protocol's episode, against the targets (one episode, seed 0)
# One design or more per family: six legs, four legs, five legs (vaulting over the middle pair, and the shorter
# stride without a middle leg), legs plus wheels (all six ports filled in the tripod's groups, with rear wheels,
# carried by four wheels, and searched splits with empty ports), wheels only (with empties).
WALKERS = ["llllll", "lnllnl", "llllln", "lllnll", "llllnl", "lwllwl", "llwwll", "lllwll", "lwwwwl", "lwllnl", "llnwnl",
           "nlwnnw", "wlnwnw", "llnwwn", "wwnlln", "wwwwww", "wnwnwn", "wwnwwn"]


@pytest.mark.slow
@pytest.mark.parametrize("letters", WALKERS)
def test_baseline_walks_every_family_on_flat_ground(letters):
    design = Design.from_string(letters)
    report = check_design(design)
    assert report.accepted, report.reason
    six_limbs = all(p is not None for p in design.ports)
    target = 4.5 if six_limbs else 3.0
    with Simulator(design, make_terrain("flat", 10.0)) as sim:
        controller = make_controller("tripod", design, sim.config.control_dt)
        assert isinstance(controller, TripodController) and controller.family == report.family
        run = run_episode(sim, controller, PROTOCOL_STEPS, seed=0)
    assert not run.flipped
    assert run.distance >= target, f"{letters} ({report.family}) walked {run.distance:.2f} m < {target:.2f} m"
    print(f"{letters} {report.family}: {run.distance:.2f} m in {PROTOCOL_STEPS} steps (target {target:.2f} m)")


def test_four_leg_arrangements_are_accepted_or_refused_by_the_check():
    """Of the four-legged designs without wheels, those the two-group gait cannot keep supported are refused
    (they cannot walk with it), the others accepted; the corner quadruped trots."""
    verdicts = {}
    for empties in ((1, 2), (1, 3), (1, 4), (1, 5), (1, 6), (2, 3), (2, 4), (2, 5), (2, 6), (3, 4), (3, 5), (3, 6),
                    (4, 5), (4, 6), (5, 6)):
        letters = "".join("n" if p in empties else "l" for p in range(1, 7))
        report = check_design(Design.from_string(letters))
        verdicts[letters] = report.family
        assert report.family in ("trot", "none")
        assert report.accepted == (min(report.phase_margins) >= -DYNAMIC_TOLERANCE)
    assert verdicts["lnllnl"] == "trot" and verdicts["nlllln"] == "none"


def test_compare_refuses_a_design_the_baseline_cannot_walk_before_any_episode():
    from modbot.compare import compare

    with pytest.raises(ValueError, match="design lnlnln: the tripod baseline cannot walk it"):
        compare("zero", "tripod", [Design.from_string("lwllwl")], [Design.from_string("lnlnln")], ["flat"],
                ["curbs"], [2.0], episodes=1, steps=2, workers=1, progress=False)


def test_bench_gaits_walks_as_the_evaluation_protocol_does(tmp_path):
    from modbot.bench.gaits import benchmark_gaits, walk_design
    from modbot.evaluate import evaluate

    row = evaluate("tripod", [Design.from_string("lwllwl")], ["flat"], [10.0], episodes=2, steps=12, workers=1,
                   progress=False)[0]
    assert walk_design("lwllwl", 2, 12)["distances"] == row["distances"]
    figures = benchmark_gaits(episodes=1, steps=12, designs=["lwllwl", "lnlnln"], workers=1, progress=False)
    by_design = {e["design"]: e for e in figures["per_design"]}
    assert by_design["lnlnln"]["accepted"] is False and "mean_m" not in by_design["lnlnln"]
    assert by_design["lwllwl"]["family"] == "legs+wheels" and by_design["lwllwl"]["distances_m"][0] > 0.1
    assert figures["evaluated"] == 1 and figures["missed"] == ["lwllwl"]  # 12 steps fall short of 4.5 m


def test_studio_design_tab_readout():
    from app.gui import stability_readout

    walks = stability_readout(Design.from_string("lnllnl"))
    assert "✓" in walks and "standing margin" in walks and "trot" in walks
    refused = stability_readout(Design.from_string("lnlnln"))
    assert "✗" in refused and "cannot walk" in refused


def test_the_plan_checks_the_stroke_the_controller_walks():
    from modbot.control.tripod import TripodConfig
    from modbot.design import gait_plan

    assert (TripodConfig().speed, TripodConfig().period) == (gait_plan.SPEED, gait_plan.PERIOD)


def _feet_down(controller: TripodController, port: int, times: np.ndarray) -> np.ndarray:
    """Whether ``port``'s foot is in stance at each time: its target at the stance height."""
    home_z = controller._feet[port][2] - controller.config.stance_depth
    return np.array([abs(controller._foot_target(port, t, 0.0)[2] - home_z) < 1e-12 for t in times])


def test_overlapping_stances_swing_one_group_at_a_time_over_the_same_ground_speed():
    design = Design.from_string("llnwwn")  # two legs beside two wheels: the plan overlaps the legs' stances
    plan = plan_gait(design)
    duty = gait_plan.OVERLAPPING_STANCE[0][1]
    assert dict(plan.settings)["duty"] == pytest.approx(duty) and plan.groups == ((1,), (2,))
    controller = TripodController(design, plan=plan)
    period, speed = controller.config.period, controller.config.speed
    times = (np.arange(400) + 0.5) / 400 * period  # off the phase boundaries, where a foot is at stance height
    down = {port: _feet_down(controller, port, times) for port in (1, 2)}
    assert down[1].mean() == pytest.approx(duty, abs=0.01) and down[2].mean() == pytest.approx(duty, abs=0.01)
    assert (down[1] | down[2]).all()  # never both in the air
    # A stance foot moves back at the ground speed: over its stance it covers speed × duty × period.
    start, end = controller._foot_target(1, 1e-9, 0.0), controller._foot_target(1, duty * period - 1e-9, 0.0)
    assert start[0] - end[0] == pytest.approx(speed * duty * period, abs=1e-6)
    assert plan.stroke == pytest.approx(speed * duty * period)
    assert plan.judged_stroke == pytest.approx(speed * 0.5 * period)  # the check's stroke: as if half-and-half


def test_half_and_half_gaits_keep_alternating_groups():
    controller = TripodController(Design.from_string("llllll"))
    assert controller.config.duty == 0.5 and plan_gait(controller.design).settings == ()
    times = (np.arange(400) + 0.5) / 400
    down1, down2 = _feet_down(controller, 1, times), _feet_down(controller, 2, times)
    assert (down1 != down2).all()  # exactly one tripod in stance at any time


def test_overlap_is_only_for_designs_a_swing_leaves_on_three_contacts():
    # 0.75 where a swing leaves three contacts or fewer (0.85 with a single leg, or with two on the narrowest
    # stances), 0.6 on the other searched splits with pressed feet and on three legs on one side beside three wheels,
    # half-and-half elsewhere (the shipped designs' tripod groups, the other three-leg three-wheel designs, wheels
    # that carry the robot, all legs).
    for letters, duty in [("llnwwn", 0.75), ("nnwwll", 0.75), ("wlnwnn", 0.85), ("nlwnnw", 0.85), ("nllnww", 0.85),
                          ("wwnlln", 0.85), ("wwnwll", 0.6), ("lnwlln", 0.6),
                          ("lllwww", 0.6), ("wwwlll", 0.6), ("lwlwwl", 0.5), ("lwllwl", 0.5), ("llllll", 0.5)]:
        plan = plan_gait(Design.from_string(letters))
        assert dict(plan.settings).get("duty", 0.5) == duty, (letters, plan.settings)
