"""5a. The simulation thread of one browser tab, fed by a command queue.

PyBullet is not thread-safe and viser runs plain callbacks concurrently on a thread pool, so each tab's
``SimWorker`` thread is the only code that touches that tab's ``Simulator`` objects (the robot and the optional
comparison ghost) and its controllers. GUI callbacks only ``submit`` commands. The worker reports through a
``Display`` (``app.session.Session`` draws with viser; the tests use a recorder).

Loop: drain the queue (rebuild commands are coalesced: dragging the height slider rebuilds once), then while
playing, step the physics at the control rate (12 Hz) against the wall clock times the speed factor, and publish
link poses at ``fps`` (default 40 Hz) — between two control steps the two PyBullet pose sets are interpolated
(positions linearly, quaternions by normalised lerp), so the stream is smooth although the physics state
changes only 12 times per simulated second. At ``speed=inf`` ("max") it steps as fast as it can for most of
each frame and publishes the newest poses.

Failures never end the thread: a controller that cannot be built or that fails to act on the design falls back
to the previous one or the tripod baseline, a simulation error pauses and rebuilds the world, and a design or
terrain that cannot be built keeps the previous world; each is reported with ``Display.notify``.
"""

from __future__ import annotations

import math
import queue
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol
from collections.abc import Callable

import numpy as np

from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.sim.blindfold import flat_heightmap
from modbot.sim.layout import CONTROL_DT, heading

TRIPOD = "tripod"


class Display(Protocol):
    def robot_built(self, slot: str, design: Design, link_names: list[str], positions: np.ndarray,
                    wxyz: np.ndarray) -> None: ...

    def robot_removed(self, slot: str) -> None: ...

    def terrain_built(self, terrain) -> None: ...

    def frame(self, frame: Frame) -> None: ...

    def controller_changed(self, slot: str, spec: str) -> None: ...

    def playing_changed(self, playing: bool) -> None: ...

    def notify(self, title: str, body: str, level: str = "error") -> None: ...

    def protocol_progress(self, protocol: Protocol) -> None: ...


PROTOCOL_STEPS = 200  # the paper's episode: 200 control steps at 12 Hz, 16.7 s


def protocol_start_seed(seed: int) -> int:
    """The start (perturbation) seed of the first episode of ``modbot eval --seed SEED`` (modbot.evaluate)."""
    return seed * 1000


@dataclass
class ProtocolTrack:
    """One robot's protocol episode: distance over time, and how it ended."""

    controller: str
    blind: bool
    times: list = field(default_factory=list)
    distances: list = field(default_factory=list)
    done: bool = False
    flipped: bool = False
    heading_error: float = 0.0  # |yaw| at the end, rad

    @property
    def distance(self) -> float:
        return self.distances[-1] if self.distances else 0.0

    @property
    def steps(self) -> int:
        return len(self.times) - 1


@dataclass
class Protocol:
    """A protocol run in progress or finished: the episode of ``modbot eval --seed SEED --episodes 1`` for the
    robot and the ghost. Each episode ends after ``steps`` control steps, or when the body flips (as in eval)."""

    seed: int
    design: str
    terrain: str
    height_cm: float
    steps: int = PROTOCOL_STEPS
    tracks: dict = field(default_factory=dict)  # slot ("main", "ghost") -> ProtocolTrack
    finished: bool = False
    cancelled: str = ""  # why it stopped early (a reset, a rebuild)

    @property
    def start_seed(self) -> int:
        return protocol_start_seed(self.seed)


@dataclass
class Frame:
    """What one published tick carries."""

    positions: np.ndarray  # (L+1, 3) link world positions, interpolated
    wxyz: np.ndarray  # (L+1, 4)
    state: np.ndarray  # newest simulator state
    heightmap: np.ndarray  # (21, 21) what the controller was fed at the newest step
    blind: bool
    readouts: dict
    new_step: bool  # a control step happened since the previous frame
    ghost_positions: np.ndarray | None = None
    ghost_wxyz: np.ndarray | None = None


@dataclass
class _World:
    """One simulator + controller pair (the robot, or the ghost)."""

    sim: object
    controller: object
    spec: str
    link_names: list[str]
    prev: tuple[np.ndarray, np.ndarray] | None = None
    cur: tuple[np.ndarray, np.ndarray] | None = None
    state: np.ndarray | None = None
    heightmap: np.ndarray | None = None
    x0: float = 0.0
    speed_ema: float = 0.0
    torque: object = None  # the policy file's torque estimator, stepped beside the controller (or None)
    torque_estimate: np.ndarray | None = None  # its estimate for the newest step, N·m
    torque_sim: np.ndarray | None = None  # the simulator's torques over the newest step, N·m


@dataclass
class WorkerStats:
    steps: int = 0
    frames: int = 0
    frame_times: deque = field(default_factory=lambda: deque(maxlen=400))
    step_wall: float = 0.0  # wall seconds spent stepping (physics + controller)
    last_build_s: float = 0.0  # wall seconds of the last design rebuild (sim + display)
    last_build_done: float = 0.0  # time.perf_counter() when the last robot rebuild was handed to the display
    builds: int = 0
    errors: int = 0
    step_times: deque = field(default_factory=lambda: deque(maxlen=5000))  # (perf_counter, sim time) per step


def link_names_of(sim) -> list[str]:
    from modbot.bullet import pybullet

    pb = pybullet()

    n = pb.getNumJoints(sim.robot, physicsClientId=sim.client)
    base = pb.getBodyInfo(sim.robot, physicsClientId=sim.client)[0].decode()
    return [base] + [pb.getJointInfo(sim.robot, i, physicsClientId=sim.client)[12].decode() for i in range(n)]


def _nlerp(q0: np.ndarray, q1: np.ndarray, a: float) -> np.ndarray:
    sign = np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0, -1.0, 1.0)
    q = (1 - a) * q0 + a * sign * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


_TORCH_THREADS_SET = False


def default_controller_factory(spec: str, design: Design):
    global _TORCH_THREADS_SET
    from modbot.control.registry import make_controller

    if str(spec).endswith(".pt") and not _TORCH_THREADS_SET:
        # One policy step is a few small matrix products: torch's intra-op threads only contend with the
        # physics, the pose stream and the other tabs (measured: 17 ms per act with 2 threads, 4.6 ms with 1).
        import torch

        torch.set_num_threads(1)
        _TORCH_THREADS_SET = True
    return make_controller(spec, design)


def default_torque_factory(spec: str, design: Design):
    """The torque estimator of a policy file (``modbot train-torque``) for the running design, or None."""
    if not str(spec).endswith(".pt"):
        return None
    from modbot.train.torque import TorqueStepper

    return TorqueStepper.from_checkpoint(spec, design)


def default_sim_factory(design: Design, terrain):
    from modbot.sim.simulator import Simulator

    return Simulator(design, terrain)


def default_terrain_factory(name: str, height_cm: float, seed: int):
    from modbot.terrain import make_terrain

    return make_terrain(name, height_cm, seed)


class SimWorker(threading.Thread):
    """One tab's simulation thread. Start with ``start()``; stop with ``stop()`` (joins, closes the sims)."""

    def __init__(self, display: Display, design: Design, terrain: tuple[str, float, int] = ("stairs", 10.0, 0),
                 controller: str = TRIPOD, fps: float = 40.0, speed: float = 1.0, name: str = "sim",
                 sim_factory: Callable = default_sim_factory, controller_factory: Callable = default_controller_factory,
                 terrain_factory: Callable = default_terrain_factory,
                 torque_factory: Callable = default_torque_factory):
        super().__init__(name=name, daemon=True)
        self.torque_factory = torque_factory
        self.display = display
        self.commands: queue.Queue = queue.Queue()
        self.fps = fps
        self.speed = speed
        self.sim_factory, self.controller_factory = sim_factory, controller_factory
        self.terrain_factory = terrain_factory
        # Settings (what the user asked for) and what is live.
        self.design = design
        self.terrain_args = tuple(terrain)
        self.controller_spec = controller
        self.compare = False
        self.ghost_spec = TRIPOD
        self.blind = False  # the main robot's blindfold
        self.ghost_blind = False  # the ghost's own, so sighted and blind can run side by side
        self.seed = 0
        self.terrain = None
        self.main: _World | None = None
        self.ghost: _World | None = None
        self.playing = False
        self.t = 0.0  # simulated time at the newest step
        self.dt = CONTROL_DT
        self.stats = WorkerStats()
        self._halt = threading.Event()
        self._anchor: tuple[float, float] | None = None  # (wall, sim time) of the real-time clock
        self._new_step = False
        self.protocol: Protocol | None = None  # the protocol run in progress (or the last one)
        self._protocol_reported = 0.0
        self.ready = threading.Event()  # the first world is built (or failed)

    # --- the public, thread-safe side ---------------------------------------------------------------------------
    def submit(self, *command) -> None:
        """Enqueue a command: ("design", Design), ("terrain", name, height_cm, seed), ("controller", spec),
        ("compare", enabled, spec), ("play",), ("pause",), ("toggle",), ("reset",), ("step",), ("speed", x),
        ("blind", bool), ("ghost_blind", bool), ("seed", int), ("protocol",) (the paper's episode for the robot and
        the ghost, from the start of ``modbot eval --seed SEED``, SEED the terrain seed), ("call", fn, result_queue)."""
        self.commands.put(command)

    def call(self, fn: Callable, timeout: float = 10.0):
        """Run ``fn(worker)`` on the simulation thread and return its result (for tests and the benchmark)."""
        out: queue.Queue = queue.Queue()
        self.submit("call", fn, out)
        ok, value = out.get(timeout=timeout)
        if not ok:
            raise value
        return value

    def stop(self, timeout: float = 5.0) -> None:
        self._halt.set()
        self.commands.put(("stop",))
        if self.is_alive() and threading.current_thread() is not self:
            self.join(timeout)

    # --- the thread -----------------------------------------------------------------------------------------------
    def run(self) -> None:
        try:
            self._rebuild(world=True, controllers=True, ghost=True, initial=True)
            self.ready.set()
            next_frame = time.perf_counter()
            while not self._halt.is_set():
                timeout = max(0.0, next_frame - time.perf_counter()) if self.playing else 0.25
                self._drain(timeout)
                if self._halt.is_set():
                    break
                if self.playing and self.main is not None:
                    self._advance()
                    self._publish()
                    next_frame = max(next_frame + 1 / self.fps, time.perf_counter() - 0.5 / self.fps)
        except Exception:  # the loop itself must never die silently
            traceback.print_exc()
            self._notify("Simulation thread stopped", traceback.format_exc(limit=3))
        finally:
            self.ready.set()
            self._close_worlds()

    def _drain(self, timeout: float) -> None:
        try:
            first = self.commands.get(timeout=timeout) if timeout > 0 else self.commands.get_nowait()
        except queue.Empty:
            return
        batch = [first]
        while True:
            try:
                batch.append(self.commands.get_nowait())
            except queue.Empty:
                break
        need_world = need_ctl = need_ghost = refeed = False
        actions: list[tuple] = []
        for cmd in batch:
            kind = cmd[0]
            if kind == "stop":
                self._halt.set()
                return
            if kind == "design":
                if cmd[1].ports != self.design.ports or self.main is None:
                    need_world = True
                self.design = cmd[1]
            elif kind == "terrain":
                self.terrain_args = (str(cmd[1]), float(cmd[2]), int(cmd[3]))
                need_world = True
            elif kind == "controller":
                self.controller_spec = str(cmd[1])
                need_ctl = True
            elif kind == "compare":
                self.compare, self.ghost_spec = bool(cmd[1]), str(cmd[2] or TRIPOD)
                need_ghost = True
            elif kind == "speed":
                self.speed = float(cmd[1])
                self._anchor = None
            elif kind == "blind":
                refeed = refeed or bool(cmd[1]) != self.blind
                self.blind = bool(cmd[1])
            elif kind == "ghost_blind":
                refeed = refeed or bool(cmd[1]) != self.ghost_blind
                self.ghost_blind = bool(cmd[1])
            elif kind == "seed":
                self.seed = int(cmd[1])
            else:
                actions.append(cmd)
        if need_world or need_ctl or need_ghost:
            self._rebuild(world=need_world, controllers=need_ctl or need_world, ghost=need_ghost or need_world)
        elif refeed and self.main is not None:  # show what the controller is fed now, also while paused
            for w in self._worlds():
                w.heightmap = self._feed_heightmap(w)
            self._publish(force=True)
        for cmd in actions:
            self._action(cmd)

    def _action(self, cmd: tuple) -> None:
        kind = cmd[0]
        if kind == "call":
            _, fn, out = cmd
            try:
                out.put((True, fn(self)))
            except Exception as err:  # returned to the caller, who raises it
                out.put((False, err))
            return
        if self.main is None:
            if kind in ("play", "toggle", "step"):
                self._notify("Nothing to run", "no simulation is loaded; fix the design or terrain first")
            return
        if kind == "play" or (kind == "toggle" and not self.playing):
            self._set_playing(True)
        elif kind == "pause" or kind == "toggle":
            self._set_playing(False)
        elif kind == "reset":
            self._cancel_protocol("reset")
            self._reset_worlds()
            self._publish(force=True)
        elif kind == "protocol":
            self._start_protocol()
        elif kind == "step":
            self._set_playing(False)
            if self._step_once():
                self._publish(force=True, interpolate=False)
        else:
            self._notify("Unknown command", f"the simulation thread got {kind!r}")

    def _set_playing(self, playing: bool) -> None:
        if playing == self.playing:
            return
        self.playing = playing
        self._anchor = None
        self.display.playing_changed(playing)

    # --- building worlds ------------------------------------------------------------------------------------------
    def _rebuild(self, world: bool, controllers: bool, ghost: bool, initial: bool = False) -> None:
        started = time.perf_counter()
        self._cancel_protocol("the design, terrain or a controller changed")
        was_playing = self.playing
        self._set_playing(False)
        if world:
            try:
                terrain = self.terrain_factory(*self.terrain_args)
                sim = self.sim_factory(self.design, terrain)
            except Exception as err:
                self.stats.errors += 1
                what = f"design {self.design.to_string()} on terrain {self.terrain_args[0]} " \
                       f"{self.terrain_args[1]:g} cm seed {self.terrain_args[2]}"
                keep = "the previous world stays loaded" if self.main is not None else "nothing is loaded"
                self._notify("Cannot build the simulation", f"{what}: {err} ({keep})")
                if self.main is not None:  # go back to what is live
                    self.design = self.main.sim.design
                    self.terrain_args = (self.terrain.spec.name, self.terrain.height_cm, self.terrain.seed) \
                        if self.terrain is not None else self.terrain_args
                return
            if self.terrain is None or self.terrain.key != terrain.key:
                self.terrain = terrain
                self.display.terrain_built(terrain)
            self.terrain = terrain
            old = self.main
            self.main = _World(sim=sim, controller=None, spec="", link_names=link_names_of(sim))
            if old is not None:
                old.sim.close()
            controllers = True
            ghost = True
        if self.main is None:
            return
        if controllers:
            self.main.controller, self.main.spec = self._make_controller(self.controller_spec, self.main.spec)
            self.controller_spec = self.main.spec
            self.display.controller_changed("main", self.main.spec)
            try:
                self.main.torque = self.torque_factory(self.main.spec, self.design)
            except Exception as err:  # the policy runs without its estimate
                self.main.torque = None
                self._notify("Torque estimator unavailable", str(err), "warning")
        if ghost:
            self._rebuild_ghost()
        self._reset_worlds()
        if world:
            p, q = self.main.cur
            self.display.robot_built("main", self.design, self.main.link_names, p, q)
            self.stats.builds += 1
            self.stats.last_build_done = time.perf_counter()
            self.stats.last_build_s = self.stats.last_build_done - started
        if self.ghost is not None and (world or ghost):
            p, q = self.ghost.cur
            self.display.robot_built("ghost", self.design, self.ghost.link_names, p, q)
        self._publish(force=True)
        if was_playing and not world and not initial:
            self._set_playing(True)

    def _make_controller(self, spec: str, fallback: str):
        try:
            return self.controller_factory(spec, self.design), spec
        except Exception as err:
            self.stats.errors += 1
            for other in (fallback, TRIPOD):
                if other and other != spec:
                    try:
                        ctl = self.controller_factory(other, self.design)
                    except Exception:
                        continue
                    self._notify("Controller unavailable",
                                 f"{spec} cannot control {self.design.to_string()}: {err}. Using {other} instead; "
                                 "the design is kept.")
                    return ctl, other
            raise

    def _rebuild_ghost(self) -> None:
        if self.ghost is not None:
            self.ghost.sim.close()
            self.ghost = None
            self.display.robot_removed("ghost")
        if not self.compare:
            return
        try:
            sim = self.sim_factory(self.design, self.terrain)
        except Exception as err:
            self._notify("Cannot build the comparison robot", str(err))
            self.compare = False
            return
        try:
            ctl, spec = self._make_controller(self.ghost_spec, "")
        except Exception as err:
            sim.close()
            self._notify("Cannot build the comparison controller", str(err))
            self.compare = False
            return
        self.ghost_spec = spec
        self.ghost = _World(sim=sim, controller=ctl, spec=spec, link_names=link_names_of(sim))
        self.display.controller_changed("ghost", spec)

    def _reset_worlds(self, start_seed: int | None = None) -> None:
        """Both worlds back to their start: the perturbed start of ``start_seed`` (default: the terrain seed)."""
        self.t = 0.0
        self._anchor = None
        start_seed = self.seed if start_seed is None else start_seed
        for w in self._worlds():
            try:
                w.state = w.sim.reset(start_seed)
                w.controller.reset(start_seed)
            except Exception as err:
                self._notify("Reset failed", f"{err}")
                continue
            w.heightmap = self._feed_heightmap(w)
            w.cur = w.sim.link_poses()
            w.prev = w.cur
            w.x0 = float(w.state[0])
            w.speed_ema = 0.0
            w.torque_estimate = w.torque_sim = None
            if w.torque is not None:
                w.torque.reset()
        self._new_step = True

    def _worlds(self) -> list[_World]:
        return [w for w in (self.main, self.ghost) if w is not None]

    def _close_worlds(self) -> None:
        for w in self._worlds():
            try:
                w.sim.close()
            except Exception:
                pass
        self.main = self.ghost = None

    # --- stepping ------------------------------------------------------------------------------------------------
    def _feed_heightmap(self, w: _World) -> np.ndarray:
        """What the controller sees: the real heightmap, or under the blindfold level ground at the height under
        the body (``modbot.sim.blindfold``, as ``modbot eval --blind``). The robot and
        the ghost each have their own blindfold."""
        if self.is_blind(w):
            return flat_heightmap(w.sim.terrain, w.state)
        return w.sim.heightmap(w.state)

    def is_blind(self, w: _World) -> bool:
        return self.ghost_blind if w is self.ghost else self.blind

    def _step_world(self, w: _World, slot: str) -> bool:
        try:
            action = w.controller.act(w.state, w.heightmap)
        except Exception as err:
            self.stats.errors += 1
            self._set_playing(False)
            if w.spec != TRIPOD:
                self._notify("Controller failed", f"{w.spec} failed on {self.design.to_string()}: {err}. "
                             "Switched to the tripod baseline; the design is kept.")
                try:
                    w.controller, w.spec = self.controller_factory(TRIPOD, self.design), TRIPOD
                    w.controller.reset(self.seed)
                    if slot == "main":
                        self.controller_spec = TRIPOD
                    else:
                        self.ghost_spec = TRIPOD
                    self.display.controller_changed(slot, TRIPOD)
                except Exception as err2:
                    self._notify("Tripod baseline failed", str(err2))
            else:
                self._notify("Controller failed", f"{w.spec} on {self.design.to_string()}: {err}")
            return False
        state, heightmap = w.state, w.heightmap
        try:
            w.state = w.sim.step(action)
            if w.torque is not None:
                w.torque_estimate = w.torque.step(state, heightmap, action)
                w.torque_sim = np.asarray(w.sim.torques, dtype=float).copy()
            w.heightmap = self._feed_heightmap(w)
            w.prev, w.cur = w.cur, w.sim.link_poses()
        except Exception as err:
            self.stats.errors += 1
            self._set_playing(False)
            self._notify("Simulation failed", f"{err}; the world was rebuilt and reset, the design is kept")
            try:
                w.sim.close()
            except Exception:
                pass
            try:
                w.sim = self.sim_factory(self.design, self.terrain)
                w.link_names = link_names_of(w.sim)
                self._reset_worlds()
            except Exception as err2:
                self._notify("Simulation could not be rebuilt", str(err2))
                if slot == "main":
                    self.main = None
                else:
                    self.ghost = None
            return False
        vx = float(w.state[6])
        w.speed_ema = vx if self.stats.steps == 0 else 0.8 * w.speed_ema + 0.2 * vx
        return True

    def _step_once(self) -> bool:
        started = time.perf_counter()
        ok = True
        p = self.protocol if self.protocol is not None and not self.protocol.finished else None
        for slot, w in (("main", self.main), ("ghost", self.ghost)):
            if w is None or (p is not None and p.tracks.get(slot) is not None and p.tracks[slot].done):
                continue  # a protocol episode that has ended stays where it ended
            if not self._step_world(w, slot):
                ok = False
                break
        self.stats.step_wall += time.perf_counter() - started
        if ok:
            self.t += self.dt
            self.stats.steps += 1
            self.stats.step_times.append((time.perf_counter(), self.t))
            self._new_step = True
            if p is not None:
                self._protocol_step(p)
        elif p is not None:
            self._cancel_protocol("a controller or the simulation failed")
        return ok

    # --- the protocol run ---------------------------------------------------------------------------------------
    def _start_protocol(self) -> None:
        """The paper's episode for the robot and the ghost: reset both to the perturbed start that
        ``modbot eval --seed SEED`` gives its first episode, then play ``PROTOCOL_STEPS`` steps."""
        name, height, seed = self.terrain.spec.name, self.terrain.height_cm, self.terrain.seed
        p = Protocol(seed=int(seed), design=self.design.to_string(), terrain=name, height_cm=float(height))
        self._cancel_protocol("a new protocol run started")
        self._reset_worlds(p.start_seed)
        for slot, w in (("main", self.main), ("ghost", self.ghost)):
            if w is not None:
                p.tracks[slot] = ProtocolTrack(controller=w.spec, blind=self.is_blind(w), times=[0.0],
                                               distances=[0.0])
        self.protocol = p
        self._report_protocol(force=True)
        self._publish(force=True)
        self._set_playing(True)

    def _protocol_step(self, p: Protocol) -> None:
        for slot, track in p.tracks.items():
            w = self.main if slot == "main" else self.ghost
            if track.done or w is None:
                continue
            track.times.append(round(self.t, 4))
            track.distances.append(float(w.state[0] - w.x0))
            if w.sim.flipped(w.state) or track.steps >= p.steps:
                track.done, track.flipped = True, bool(w.sim.flipped(w.state))
                track.heading_error = abs(heading(w.state))
                w.prev = w.cur  # drawn standing where it ended, not replaying its last step
        if all(t.done for t in p.tracks.values()):
            p.finished = True
            self._set_playing(False)
        self._report_protocol(force=p.finished)

    def _cancel_protocol(self, why: str) -> None:
        p = self.protocol
        if p is not None and not p.finished and not p.cancelled:
            p.cancelled = why
            self._report_protocol(force=True)

    def _report_protocol(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._protocol_reported < 0.25:
            return
        self._protocol_reported = now
        try:
            self.display.protocol_progress(self.protocol)
        except Exception:
            traceback.print_exc()

    def _advance(self) -> None:
        now = time.perf_counter()
        if math.isinf(self.speed):
            deadline = now + 0.8 / self.fps
            while self.playing and time.perf_counter() < deadline:
                if not self._step_once():
                    break
            self._display_t = self.t
            return
        if self._anchor is None:
            self._anchor = (now, self.t - self.dt)  # show the newest step's predecessor now, interpolate on
        wall0, sim0 = self._anchor
        target = sim0 + (now - wall0) * self.speed
        steps = 0
        while self.playing and self.t < target and steps < 50:
            if not self._step_once():
                break
            steps += 1
        if self.t < target - 0.5:  # fell behind (slow machine): drop the backlog rather than spiral
            self._anchor = (now, self.t - self.dt)
            target = self.t - self.dt
        self._display_t = min(target, self.t)

    # --- publishing ------------------------------------------------------------------------------------------
    def _interp(self, w: _World, alpha: float) -> tuple[np.ndarray, np.ndarray]:
        (p0, q0), (p1, q1) = w.prev, w.cur
        if alpha >= 1.0 or p0.shape != p1.shape:
            return p1, q1
        return p0 + alpha * (p1 - p0), _nlerp(q0, q1, alpha)

    def readouts(self) -> dict:
        w = self.main
        out = {"time": self.t, "distance": float(w.state[0] - w.x0), "speed": w.speed_ema,
               "heading_deg": math.degrees(heading(w.state)),
               "flipped": bool(w.sim.flipped(w.state)), "controller": w.spec, "blind": self.blind,
               "playing": self.playing, "speed_factor": self.speed,
               "terrain": (self.terrain.spec.name, self.terrain.height_cm, self.terrain.seed)}
        if w.torque_estimate is not None:
            out.update(torque_sim=w.torque_sim, torque_estimate=w.torque_estimate,
                       torque_modules=[(n.port, n.type, len(CATALOG.module(n.type).joints))
                                       for n in self.design.modules])
        if self.ghost is not None:
            g = self.ghost
            out.update(ghost_controller=g.spec, ghost_distance=float(g.state[0] - g.x0),
                       ghost_flipped=bool(g.sim.flipped(g.state)), ghost_blind=self.ghost_blind)
        return out

    def _publish(self, force: bool = False, interpolate: bool = True) -> None:
        w = self.main
        if w is None or w.cur is None:
            return
        alpha = 1.0
        if interpolate and not force and not math.isinf(self.speed):
            alpha = float(np.clip((getattr(self, "_display_t", self.t) - (self.t - self.dt)) / self.dt, 0, 1))
        p, q = self._interp(w, alpha)
        frame = Frame(positions=p, wxyz=q, state=w.state, heightmap=w.heightmap, blind=self.blind,
                      readouts=self.readouts(), new_step=self._new_step or force)
        if self.ghost is not None and self.ghost.cur is not None:
            frame.ghost_positions, frame.ghost_wxyz = self._interp(self.ghost, alpha)
        self._new_step = False
        try:
            self.display.frame(frame)
        except Exception as err:  # a display error must not stop the physics
            self.stats.errors += 1
            traceback.print_exc()
            self._notify("Display update failed", str(err))
        self.stats.frames += 1
        self.stats.frame_times.append(time.perf_counter())

    def _notify(self, title: str, body: str, level: str = "error") -> None:
        try:
            self.display.notify(title, body, level)
        except Exception:
            traceback.print_exc()
