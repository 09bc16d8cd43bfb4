"""5b. One browser tab: its design editor, its scene and panels, its simulation thread; and the session limit.

Each tab (``viser.ClientHandle``) gets a ``Session``: a ``DesignEditor`` (guarded by a lock, since viser runs
plain callbacks concurrently), the scene views of ``app.scene`` in ``client.scene``, the panels of ``app.gui``
in ``client.gui``, and a ``SimWorker`` thread (``app.sim_worker``) that owns the tab's PyBullet clients.
GUI callbacks edit the editor or ``submit`` commands; the worker calls back the ``Display`` methods below
(``robot_built``, ``frame``, ...) from its own thread, the only thread that writes the robot's scene nodes.

``SessionLimit`` bounds the number of live simulations; tabs beyond it wait (and are told so) and get a
session when another tab closes.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections import deque

import numpy as np

from app import options
from app.gui import StudioGui
from app.scene import HeightmapView, PortMarkers, RobotView, draw_terrain
from app.sim_worker import Frame, SimWorker
from app.state import DesignEditor, check_save_name, save_design
from modbot.design.design import Design, DesignError
from modbot.design.library import available, groups



def training_config(current: Design, terrain: str, seed: int, controller_spec: str, designs: str, terrains: str,
                    iterations: int, finetune: bool, preset: str = options.NO_PRESET) -> dict:
    """A TrainConfig document for the Train tab's choices: the preset's fields with the studio's designs,
    terrains, iterations, checkpoint to fine-tune (the Run tab's controller, if it is a checkpoint) and seed."""
    from app.gui import TRAIN_DESIGNS, TRAIN_TERRAINS

    if designs not in TRAIN_DESIGNS:
        raise ValueError(f"designs {designs!r}: choose one of {', '.join(TRAIN_DESIGNS)}")
    if terrains not in TRAIN_TERRAINS:
        raise ValueError(f"terrains {terrains!r}: choose one of {', '.join(TRAIN_TERRAINS)}")
    if int(iterations) < 1:
        raise ValueError(f"iterations {iterations}: must be at least 1")
    named = available()
    group = [Design.load(named[n]).to_string() for n in groups().get("train", []) if n in named]
    chosen = {TRAIN_DESIGNS[0]: [current.to_string()], TRAIN_DESIGNS[1]: group,
              TRAIN_DESIGNS[2]: [current.to_string()] + [g for g in group if g != current.to_string()]}[designs]
    if not chosen:
        raise ValueError("designs: the train group is empty (designs/groups.json)")
    init = controller_spec if finetune and str(controller_spec).endswith(".pt") else None
    config = options.train_preset(preset)
    config.update(designs=chosen, terrains=[terrain] if terrains == TRAIN_TERRAINS[0] else options.terrain_names(),
                  iterations=int(iterations), init_checkpoint=init, seed=int(seed))
    return config


class SessionLimit:
    """At most ``max_sessions`` live sessions; the others queue in arrival order."""

    def __init__(self, max_sessions: int):
        if max_sessions < 1:
            raise ValueError(f"max_sessions = {max_sessions}: must be at least 1")
        self.max_sessions = max_sessions
        self._lock = threading.Lock()
        self._active: set[int] = set()
        self._waiting: list[int] = []

    def acquire(self, client_id: int) -> bool:
        """True: the client may open a session now. False: it is queued."""
        with self._lock:
            if client_id in self._active:
                return True
            if len(self._active) < self.max_sessions:
                self._active.add(client_id)
                if client_id in self._waiting:
                    self._waiting.remove(client_id)
                return True
            if client_id not in self._waiting:
                self._waiting.append(client_id)
            return False

    def release(self, client_id: int) -> int | None:
        """Free a slot (or leave the queue); returns the queued client that now gets the slot, if any."""
        with self._lock:
            if client_id in self._waiting:
                self._waiting.remove(client_id)
                return None
            if client_id not in self._active:
                return None
            self._active.discard(client_id)
            if self._waiting and len(self._active) < self.max_sessions:
                nxt = self._waiting.pop(0)
                self._active.add(nxt)
                return nxt
            return None

    def position(self, client_id: int) -> int | None:
        with self._lock:
            return self._waiting.index(client_id) + 1 if client_id in self._waiting else None

    @property
    def active(self) -> int:
        with self._lock:
            return len(self._active)


class Session:
    """The per-tab controller: GUI actions in, simulation commands out, worker reports drawn into the scene."""

    def __init__(self, client, studio):
        self.client = client
        self.studio = studio
        cfg = studio.config
        self.lock = threading.RLock()
        self.editor = DesignEditor(studio.initial_design)
        self.module = "leg"
        self.terrain_args = (cfg.terrain, float(cfg.height_cm), int(cfg.seed))
        self.controller_spec = studio.initial_controller
        self.ghost_spec = options.TRIPOD
        self.compare = False
        self.follow = True
        self.show_heightmap = True
        self.onscreen = ""  # the design whose robot is drawn
        self.closed = False
        self.last_readouts: dict = {}
        self.click_started: float | None = None
        self.last_click_event: float | None = None  # perf_counter() when the last port click reached the server
        self.click_latencies: deque = deque(maxlen=50)  # port click → rebuilt robot handed to the browser, s
        self.frame_times: deque = deque(maxlen=400)
        self.frame_costs: deque = deque(maxlen=400)  # wall seconds per pose update (one atomic block)
        self._last_readout_t = 0.0
        self._follow_xy: np.ndarray | None = None
        self._urdf_cache: dict[str, tuple[str, str]] = {}
        self._urdf_timer: threading.Timer | None = None
        self._submitted = self.editor.design.ports

        scene = client.scene
        if cfg.lite:
            scene.configure_default_lights(cast_shadow=False)
            scene.configure_environment_map(None)
            # Without the environment map, faces turned away from the sun would be black: add a soft fill.
            scene.add_light_hemisphere("/fill_light", sky_color=(255, 255, 255), ground_color=(120, 110, 100),
                                       intensity=1.2)
        self.robot_view = RobotView(scene, "/robot")
        # The comparison robot is drawn where it is simulated, translucent over the same ground: drawing it
        # beside the robot would show it on ground it does not walk on (staggered terrain differs across y).
        self.ghost_view = RobotView(scene, "/ghost", opacity=0.45)
        self.markers = PortMarkers(scene, self.on_port_click)
        self.heightmap_view = HeightmapView(scene)
        client.gui.configure_theme(control_width="large", show_share_button=False)
        self.gui = StudioGui(self, client.gui)
        self.gui.show_module(self.module, self.editor.mirror)
        self._design_changed(submit=False)
        self.show_job(studio.jobs.poll())
        try:
            client.camera.position = (-0.95, -1.2, 0.95)
            client.camera.look_at = (0.2, 0.0, 0.1)
        except Exception:
            pass  # the browser has not reported its camera yet; viser's default view is fine

        self.worker = SimWorker(self, self.editor.design, self.terrain_args, self.controller_spec,
                                fps=cfg.fps, name=f"sim-client{client.client_id}")
        self.worker.start()

    # --- lifetime ----------------------------------------------------------------------------------------------
    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self._urdf_timer is not None:
            self._urdf_timer.cancel()
        self.worker.stop()

    # --- Design tab ------------------------------------------------------------------------------------------------
    def select_module(self, label: str) -> None:
        module = str(label).strip().lower()
        if module not in ("leg", "wheel", "empty"):
            raise DesignError(f"module {label!r}: unknown; allowed: leg, wheel, empty")
        self.module = module
        self.gui.show_module(module, self.editor.mirror)

    def set_mirror(self, on: bool) -> None:
        with self.lock:
            self.editor.mirror = bool(on)
        self.gui.show_module(self.module, self.editor.mirror)

    def on_port_click(self, port: int, event=None) -> None:
        try:
            self.click_started = self.last_click_event = time.perf_counter()
            with self.lock:
                changed = self.editor.set_port(port, self.module)
            if changed:
                self._design_changed()
        except DesignError as err:
            self.notify("Port edit: not done", str(err))
        except Exception as err:
            traceback.print_exc()
            self.notify("Port edit: internal error", f"{type(err).__name__}: {err}")

    def undo(self) -> None:
        with self.lock:
            changed = self.editor.undo()
        if not changed:
            self.notify("Undo", "nothing to undo", "info")
        self._design_changed()

    def redo(self) -> None:
        with self.lock:
            changed = self.editor.redo()
        if not changed:
            self.notify("Redo", "nothing to redo", "info")
        self._design_changed()

    def load_design(self, name: str) -> None:
        named = available()
        if name not in named:
            raise DesignError(f"design {name!r} is not in designs/; available: {', '.join(named) or 'none'}")
        design = Design.load(named[name])
        with self.lock:
            self.editor.load(design)
        self._design_changed()

    def apply_port_string(self, text: str) -> None:
        with self.lock:
            self.editor.load_string(text)  # DesignError for malformed strings: guarded() notifies
        self._design_changed()

    def save_design(self, name: str, overwrite: bool = False) -> None:
        with self.lock:
            if self.editor.error:
                raise DesignError(f"the draft {self.editor.draft_string} is invalid ({self.editor.error}); "
                                  "fix it before saving")
            design = self.editor.design
        name, exists = check_save_name(name)
        if exists and not overwrite:
            self.gui.confirm_overwrite(name, lambda: self.save_design(name, overwrite=True))
            return
        path = save_design(design, name, overwrite=overwrite)
        self.notify("Design saved", f"{design.to_string()} → {path}", "success")
        self.studio.refresh_design_lists()

    def refresh_design_list(self) -> None:
        names = options.design_names()
        if names and tuple(names) != tuple(self.gui.design_dd.options):
            self.gui.design_dd.options = names

    def download_urdf(self) -> None:
        from modbot.design.urdf import urdf_string

        design = self.editor.design
        self.client.send_file_download(f"{design.to_string()}.urdf", urdf_string(design).encode(),
                                       save_immediately=True)

    def _urdf_texts(self, design: Design) -> tuple[str, str]:
        key = design.to_string()
        if key not in self._urdf_cache:
            from modbot.design.urdf import build_urdf, total_mass

            urdf = build_urdf(design)
            text = urdf.write_xml_string().decode()
            summary = (f"`{key}.urdf`: {len(urdf.robot.links)} links, {len(urdf.robot.joints)} joints "
                       f"({design.num_joints} actuated), {total_mass(design):.2f} kg")
            self._urdf_cache[key] = (summary, text)
        return self._urdf_cache[key]

    def _design_changed(self, submit: bool = True) -> None:
        with self.lock:
            editor = self.editor
            design, error = editor.design, editor.error
            ports = editor.ports
        if submit and design.ports != self._submitted:
            self._submitted = design.ports
            self.worker.submit("design", design)
        self.markers.set_kinds(ports)
        self.gui.show_design(editor)
        if not submit:
            self.gui.show_onscreen(self.onscreen or "(building)")
            self.gui.show_urdf(*self._urdf_texts(design))
        if error:
            self.notify("Invalid design", f"{error}. The simulation keeps {design.to_string()}.", "warning")

    # --- Run tab ---------------------------------------------------------------------------------------------------
    def sim_button(self, label: str) -> None:
        kind = str(label).strip().lower()
        if kind not in ("play", "pause", "reset", "step"):
            raise ValueError(f"simulation action {label!r}: unknown; allowed: Play, Pause, Reset, Step")
        self.worker.submit(kind)

    def set_speed(self, factor: float) -> None:
        factor = float(factor)
        if not factor > 0:
            raise ValueError(f"speed {factor}: must be positive")
        self.worker.submit("speed", factor)

    def set_follow(self, on: bool) -> None:
        self.follow = bool(on)
        self._follow_xy = None

    def set_heightmap_visible(self, on: bool) -> None:
        self.show_heightmap = bool(on)
        self.worker.submit("call", lambda w: self.heightmap_view.set_visible(self.show_heightmap), _Sink())

    def set_blind(self, on: bool) -> None:
        self.worker.submit("blind", bool(on))

    def set_terrain(self, name: str, height_cm: float, seed: float) -> None:
        names = options.terrain_names()
        if name not in names:
            raise ValueError(f"terrain {name!r}: not in terrains/; available: {', '.join(names)}")
        lo, hi, step = options.HEIGHT_RANGE_CM
        height = float(height_cm)
        if not lo <= height <= hi:
            raise ValueError(f"feature height {height:g} cm: allowed {lo:g}..{hi:g} cm")
        try:
            seed_i = int(seed)
        except (TypeError, ValueError):
            raise ValueError(f"seed {seed!r}: must be a whole number") from None
        if seed_i != seed or seed_i < 0:
            raise ValueError(f"seed {seed!r}: must be a whole number ≥ 0")
        self.terrain_args = (name, height, seed_i)
        self.worker.submit("terrain", name, height, seed_i)
        self.worker.submit("seed", seed_i)

    def controller_options(self) -> dict[str, str]:
        return options.controller_options(self.studio.jobs.finished_checkpoints())

    def set_controller(self, label: str) -> None:
        opts = self.controller_options()
        if label not in opts:
            raise ValueError(f"controller {label!r}: not available; choose one of {', '.join(opts)}")
        self.controller_spec = opts[label]
        self.worker.submit("controller", opts[label])

    def refresh_controllers(self) -> None:
        self.gui.set_controller_options(self.controller_options(), self.controller_spec, self.ghost_spec)

    def set_compare(self, on: bool, label: str) -> None:
        opts = self.controller_options()
        if label not in opts:
            raise ValueError(f"ghost controller {label!r}: not available; choose one of {', '.join(opts)}")
        self.compare, self.ghost_spec = bool(on), opts[label]
        self.worker.submit("compare", self.compare, self.ghost_spec)

    # --- Train tab -------------------------------------------------------------------------------------------------
    def training_config(self, designs: str, terrains: str, iterations: int, finetune: bool,
                        preset: str = options.NO_PRESET) -> dict:
        return training_config(self.editor.design, self.terrain_args[0], self.terrain_args[2],
                               self.controller_spec, designs, terrains, iterations, finetune, preset)

    def start_training(self, designs: str, terrains: str, iterations: int, finetune: bool,
                       preset: str = options.NO_PRESET) -> None:
        from app.jobs import JobError

        config = self.training_config(designs, terrains, iterations, finetune, preset)
        try:
            status = self.studio.jobs.start(config)
        except JobError as err:
            self.notify("Training not started", str(err))
            return
        note = "" if config["init_checkpoint"] or not finetune else " (no checkpoint selected: from scratch)"
        self.notify("Training started", f"{status.name}: {', '.join(config['designs'])} on "
                    f"{', '.join(config['terrains'])}{note}", "success")
        self.studio.broadcast_job()

    def cancel_training(self) -> None:
        if not self.studio.jobs.cancel():
            self.notify("Cancel training", "no training job is running", "info")
        self.studio.broadcast_job()

    def show_job(self, status) -> None:
        self.gui.show_job(status)

    def job_runs(self) -> list[dict]:
        """The studio's job folders (``JobManager.runs``), for the Train tab's list."""
        return self.studio.jobs.runs()

    def delete_job(self, name: str) -> None:
        """Delete one finished job folder (its data, checkpoints and logs), then refresh every tab's lists."""
        from app.jobs import JobError

        try:
            freed = self.studio.jobs.delete(name)
        except JobError as err:
            self.notify("Delete job: not done", str(err))
            return
        self.notify("Job deleted", f"{name}: {freed / 1e6:.1f} MB freed", "success")
        for s in self.studio.session_list():
            s.refresh_controllers()
            s.gui.show_job_runs(s.job_runs())

    # --- Display (called from the worker thread) ----------------------------------------------------------------
    def robot_built(self, slot: str, design: Design, link_names, positions, wxyz) -> None:
        view = self.robot_view if slot == "main" else self.ghost_view
        with self.client.atomic():
            if view.design is not None and view.design.ports == design.ports and view.link_names == link_names:
                view.update(positions, wxyz)
            else:
                view.build(design, link_names, positions, wxyz)
            if slot == "main":
                self.markers.follow(positions[0], wxyz[0])
                self.onscreen = design.to_string()
                self.gui.show_onscreen(self.onscreen)
        self.client.flush()
        if slot == "main":
            if self.click_started is not None:
                self.click_latencies.append(time.perf_counter() - self.click_started)
                self.click_started = None
            self._schedule_urdf(design)

    def _schedule_urdf(self, design: Design, delay: float = 0.4) -> None:
        """Refresh the URDF panel shortly after the robot is drawn: making the text (~60 ms of Python) and
        shipping ~20 kB right away would hold up the robot's own messages; rapid edits coalesce."""
        if self._urdf_timer is not None:
            self._urdf_timer.cancel()

        def show() -> None:
            try:
                if not self.closed and self.onscreen == design.to_string():
                    self.gui.show_urdf(*self._urdf_texts(design))
            except Exception:
                traceback.print_exc()

        self._urdf_timer = threading.Timer(delay, show)
        self._urdf_timer.daemon = True
        self._urdf_timer.start()

    def robot_removed(self, slot: str) -> None:
        (self.robot_view if slot == "main" else self.ghost_view).clear()

    def terrain_built(self, terrain) -> None:
        draw_terrain(self.client.scene, terrain)

    def frame(self, f: Frame) -> None:
        now = time.perf_counter()
        with self.client.atomic():
            self.robot_view.update(f.positions, f.wxyz)
            self.markers.follow(f.positions[0], f.wxyz[0])
            if f.ghost_positions is not None and self.ghost_view.frames:
                self.ghost_view.update(f.ghost_positions, f.ghost_wxyz)
            if f.new_step and self.show_heightmap:
                self.heightmap_view.update(f.state, f.heightmap, f.blind)
            if self.follow:
                self._follow_camera(f.positions[0])
            if f.new_step and (now - self._last_readout_t > 0.1 or not f.readouts["playing"]):
                self.gui.show_readouts(f.readouts)
                self._last_readout_t = now
        self.last_readouts = f.readouts
        self.frame_times.append(now)
        self.frame_costs.append(time.perf_counter() - now)

    def _follow_camera(self, body_position) -> None:
        xy = np.asarray(body_position[:2], dtype=float)
        if self._follow_xy is None:
            self._follow_xy = xy
            return
        delta = xy - self._follow_xy
        if float(np.hypot(*delta)) < 0.005:
            return
        try:
            self.client.camera.position = self.client.camera.position + np.array([delta[0], delta[1], 0.0])
            self._follow_xy = xy
        except Exception:
            pass  # no camera reported yet

    def controller_changed(self, slot: str, spec: str) -> None:
        if slot == "main":
            self.controller_spec = spec
        else:
            self.ghost_spec = spec
        self.gui.set_controller_options(self.controller_options(), self.controller_spec, self.ghost_spec)

    def playing_changed(self, playing: bool) -> None:
        if self.last_readouts:
            self.gui.show_readouts({**self.last_readouts, "playing": playing})

    def notify(self, title: str, body: str, level: str = "error") -> None:
        if self.closed:
            return
        colour = {"error": "red", "warning": "yellow", "success": "green", "info": "blue"}.get(level, "blue")
        try:
            self.client.add_notification(title, body, color=colour, with_close_button=True,
                                         auto_close_seconds=12.0 if level == "error" else 6.0)
        except Exception:
            traceback.print_exc()

    # --- for tests and the benchmark ------------------------------------------------------------------------------
    def port_marker_world(self, port: int) -> np.ndarray:
        return self.markers.world_position(port)


class _Sink:
    """A result queue nobody reads (for fire-and-forget ``call`` commands)."""

    def put(self, item) -> None:
        pass

