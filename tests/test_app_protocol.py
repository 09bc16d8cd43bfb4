"""The studio's protocol run: the paper's 200-step episode for the robot and the ghost, with the same figures as
``modbot eval`` for that seed (the first episode of ``modbot eval --seed SEED``)."""

import math

import pytest

from app.sim_worker import PROTOCOL_STEPS, SimWorker
from modbot import paths
from modbot.design.design import Design
from modbot.evaluate import evaluate
from test_app_session import Recorder, wait_until

SHIPPED = str(paths.checkpoints_dir() / "modbot-paper.pt")


class ProtocolRecorder(Recorder):
    def __init__(self):
        super().__init__()
        self.protocols = []

    def protocol_progress(self, protocol):
        with self.lock:
            self.protocols.append(protocol)


@pytest.mark.slow
@pytest.mark.parametrize("terrain,height,seed", [("stairs", 10.0, 3)])
def test_protocol_run_gives_the_figures_of_modbot_eval(terrain, height, seed):
    rec = ProtocolRecorder()
    w = SimWorker(rec, Design.from_string("lwllwl"), (terrain, height, seed), "tripod", fps=40)
    w.start()
    try:
        assert w.ready.wait(60)
        w.submit("compare", True, SHIPPED)
        w.submit("speed", math.inf)
        w.call(lambda w: None, timeout=60)
        w.submit("protocol")
        assert wait_until(lambda: rec.protocols and rec.protocols[-1].finished, timeout=240)
        p = rec.protocols[-1]
        assert not p.cancelled and (p.seed, p.start_seed, p.terrain, p.height_cm) == (seed, 1000 * seed, terrain,
                                                                                       height)
        assert w.call(lambda w: w.playing) is False  # the episode ends the run
        for slot, controller in (("main", "tripod"), ("ghost", SHIPPED)):
            track = p.tracks[slot]
            assert track.controller == controller and track.done
            assert track.steps == PROTOCOL_STEPS or track.flipped
            row = evaluate(controller, [Design.from_string("lwllwl")], [terrain], [height], episodes=1,
                           steps=PROTOCOL_STEPS, seed=seed, workers=1, progress=False)[0]
            assert round(track.distance, 4) == row["distances"][0], slot
            assert bool(track.flipped) == bool(row["flipped"])
            assert round(track.heading_error, 4) == pytest.approx(row["end_abs_yaw"], abs=1e-4)
            assert len(track.times) == len(track.distances) == track.steps + 1
        assert p.tracks["main"].distance != p.tracks["ghost"].distance  # two different controllers, two figures
    finally:
        w.stop()


def test_a_reset_stops_a_protocol_run():
    rec = ProtocolRecorder()
    w = SimWorker(rec, Design.from_string("llllll"), ("flat", 0.0, 0), "tripod", fps=40)
    w.start()
    try:
        assert w.ready.wait(60)
        w.submit("protocol")
        assert wait_until(lambda: rec.protocols and rec.protocols[-1].tracks["main"].steps >= 2, timeout=30)
        w.submit("reset")
        assert wait_until(lambda: rec.protocols[-1].cancelled == "reset", timeout=10)
        assert not rec.protocols[-1].finished
    finally:
        w.stop()
