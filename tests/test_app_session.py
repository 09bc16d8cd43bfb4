"""The studio's simulation thread and command queue, the session limit and the CLI, without a browser."""

import math
import threading
import time

import numpy as np
import pytest

from app.session import SessionLimit
from app.sim_worker import SimWorker
from modbot.design.design import Design


class Recorder:
    """A Display that records what the worker reports."""

    def __init__(self):
        self.lock = threading.Lock()
        self.built, self.frames, self.notes, self.controllers, self.terrains = [], [], [], [], []

    def robot_built(self, slot, design, link_names, positions, wxyz):
        assert len(link_names) == len(positions) == len(wxyz)
        with self.lock:
            self.built.append((slot, design.to_string(), list(link_names)))

    def robot_removed(self, slot):
        pass

    def terrain_built(self, terrain):
        with self.lock:
            self.terrains.append(terrain.key)

    def frame(self, f):
        assert np.allclose(np.linalg.norm(f.wxyz, axis=1), 1.0, atol=1e-6)
        with self.lock:
            self.frames.append(f)

    def controller_changed(self, slot, spec):
        with self.lock:
            self.controllers.append((slot, spec))

    def playing_changed(self, playing):
        pass

    def notify(self, title, body, level="error"):
        with self.lock:
            self.notes.append((title, body))


def wait_until(pred, timeout=10.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return False


class BadActController:
    name = "bad"

    def reset(self, seed=None):
        pass

    def act(self, state, heightmap):
        raise ValueError("policy expects 18 joints")


def factory(spec, design):
    from modbot.control.registry import make_controller

    if spec == "broken.pt":
        raise FileNotFoundError("controller: checkpoint broken.pt does not exist")
    if spec == "badact":
        return BadActController()
    return make_controller(spec, design)


@pytest.fixture()
def worker():
    rec = Recorder()
    w = SimWorker(rec, Design.from_string("lwllwl"), ("flat", 0.0, 0), "tripod", fps=30,
                  controller_factory=factory)
    w.start()
    assert w.ready.wait(20)
    yield w, rec
    w.stop()
    assert not w.is_alive()


def test_builds_streams_and_walks_forward(worker):
    w, rec = worker
    assert rec.built[0][0] == "main" and rec.built[0][2][0] == "body"
    assert len(rec.built[0][2]) == 1 + 16  # base + 4 legs x 3 + 2 wheels x 2
    w.submit("speed", math.inf)
    w.submit("play")
    # frames stream at a wall-clock rate, the simulation as fast as it can: on a fast machine 3 s of it may be over
    # before the sixth frame
    assert wait_until(lambda: w.t > 3.0 and len(rec.frames) > 5)
    w.submit("pause")
    r = w.call(lambda w: w.readouts())
    assert r["distance"] > 0.2 and not r["flipped"] and r["controller"] == "tripod"
    assert abs(r["heading_deg"]) < 10  # the tripod steers to face +x
    assert rec.frames[-1].heightmap.shape == (21, 21)
    n = w.stats.steps
    w.submit("step")
    assert w.call(lambda w: w.stats.steps) == n + 1
    w.submit("reset")
    assert w.call(lambda w: w.t) == 0.0


def test_real_time_pace_and_pose_stream_rate(worker):
    w, rec = worker
    frames0 = len(rec.frames)
    w.submit("play")
    time.sleep(1.5)
    w.submit("pause")
    t = w.call(lambda w: w.t)
    assert 1.0 < t < 2.0  # real time: ~1.5 simulated seconds
    assert len(rec.frames) - frames0 > 25  # 30 Hz target
    # Interpolated frames between control steps: more distinct poses than control steps.
    xs = {round(float(f.positions[0][0]), 6) for f in rec.frames[frames0:]}
    assert len(xs) > w.stats.steps


def test_commands_from_many_threads(worker):
    w, rec = worker

    def spam(k):
        for i in range(20):
            w.submit(["play", "pause", "toggle", "blind"][i % 4], *([bool(i % 2)] if i % 4 == 3 else []))

    threads = [threading.Thread(target=spam, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert w.call(lambda w: True) is True and w.is_alive()
    assert not rec.notes


def test_rebuilds_are_coalesced_and_bad_terrain_keeps_world(worker):
    w, rec = worker
    builds = w.stats.builds
    for h in range(0, 20, 2):
        w.submit("terrain", "curbs", float(h), 0)
    w.call(lambda w: None)
    assert w.stats.builds - builds <= 2 and rec.terrains[-1] == "curbs-18cm-s0"
    w.submit("terrain", "no-such-terrain", 4.0, 0)
    w.call(lambda w: None)
    assert any("Cannot build" in t for t, _ in rec.notes)
    assert w.call(lambda w: w.terrain.key) == "curbs-18cm-s0" and w.main is not None


def test_design_change_rebuilds_robot(worker):
    w, rec = worker
    w.submit("design", Design.from_string("wnnnnw"))
    assert wait_until(lambda: rec.built[-1][1] == "wnnnnw")
    assert len(rec.built[-1][2]) == 1 + 4


def test_missing_checkpoint_falls_back_and_keeps_design(worker):
    w, rec = worker
    w.submit("controller", "broken.pt")
    w.call(lambda w: None)
    assert rec.notes and "broken.pt" in rec.notes[-1][1] and "design is kept" in rec.notes[-1][1]
    assert w.call(lambda w: (w.main.spec, w.design.to_string())) == ("tripod", "lwllwl")


def test_failing_controller_notifies_and_switches_to_tripod(worker):
    w, rec = worker
    w.submit("controller", "badact")
    w.submit("play")
    assert wait_until(lambda: any("Controller failed" in t for t, _ in rec.notes))
    assert w.call(lambda w: (w.main.spec, w.playing)) == ("tripod", False)
    w.submit("step")
    assert w.call(lambda w: w.stats.steps) >= 1  # still answers


def test_blindfold_feeds_flat_heightmap_and_compare_ghost(worker):
    w, rec = worker
    w.submit("terrain", "stairs", 10.0, 0)
    w.submit("blind", True)
    w.submit("compare", True, "tripod")
    w.submit("step")
    f = w.call(lambda w: (w.main.heightmap, w.ghost is not None))
    assert f[1] and np.ptp(f[0]) == 0.0
    assert rec.frames[-1].ghost_positions is not None
    w.submit("blind", False)
    hm, real = w.call(lambda w: (w.main.heightmap, w.main.sim.heightmap(w.main.state)))
    np.testing.assert_array_equal(hm, real)  # refreshed at once, before any step
    assert rec.frames[-1].blind is False
    w.submit("step")
    hm, real = w.call(lambda w: (w.main.heightmap, w.main.sim.heightmap(w.main.state)))
    np.testing.assert_array_equal(hm, real)


def test_session_limit():
    lim = SessionLimit(2)
    assert lim.acquire(1) and lim.acquire(2)
    assert not lim.acquire(3) and not lim.acquire(4)
    assert lim.position(3) == 1 and lim.position(4) == 2 and lim.active == 2
    assert lim.release(4) is None  # leaving the queue frees nothing
    assert lim.release(1) == 3  # the first waiting tab gets the slot
    assert lim.active == 2 and lim.release(99) is None
    with pytest.raises(ValueError):
        SessionLimit(0)


def test_serve_cli_routes_train(monkeypatch, capsys):
    import app.serve as serve
    import modbot.cli

    calls = []
    monkeypatch.setattr(modbot.cli, "main", lambda argv: calls.append(argv) or 0)
    assert serve.main(["--train", "--config", "x.yaml", "--quiet"]) == 0
    assert serve.main(["--train"]) == 0
    assert calls == [["train", "--config", "x.yaml", "--quiet"], ["train"]]
    assert serve.main(["--config", "x.yaml"]) == 2  # --config without --train
    assert "only applies with --train" in capsys.readouterr().err


def test_studio_rejects_bad_arguments():
    from app.server import Studio, StudioConfig
    from modbot.design.design import DesignError

    with pytest.raises(DesignError):
        Studio(StudioConfig(design="xyz"))
    with pytest.raises(ValueError, match="terrain"):
        Studio(StudioConfig(terrain="lava"))
    with pytest.raises(ValueError, match="height"):
        Studio(StudioConfig(height_cm=50))
    with pytest.raises(FileNotFoundError):
        Studio(StudioConfig(checkpoint="/nope/x.pt"))
