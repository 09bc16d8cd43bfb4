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
from pathlib import Path

import numpy as np

from app import options, page
from app.gui import StudioGui
from app.scene import HeightmapView, PortMarkers, RobotView, draw_terrain, mesh_material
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


# The default view: from behind-left and above, looking a little ahead of the body.
VIEW_OFFSET = np.array([-1.15, -1.2, 0.85])  # camera position − look-at point, m
LOOK_AHEAD = np.array([0.2, 0.0, -0.1])  # look-at point − body position, m


def follow_target(body_position) -> np.ndarray:
    """Where the camera looks for a robot body at ``body_position``."""
    return np.asarray(body_position, dtype=float)[:3] + LOOK_AHEAD


# How often the heightmap points move while a run plays, Hz. A points update costs the browser more than a pose
# update: under software WebGL the light render plays at 24 instead of 29 frames per second with them moving at
# 15 Hz (docs/studio.md), so it moves them less often.
HEIGHTMAP_HZ_FULL = 15.0
HEIGHTMAP_HZ_LITE = 5.0
GHOST_IN_VIEW_M = 2.5  # the camera frames robot and ghost together while they are at most this far apart


def view_centre(body, ghost_body=None) -> np.ndarray:
    """What the camera follows: the robot's body, or the middle of robot and ghost while both fit in the view
    (beyond ``GHOST_IN_VIEW_M`` apart, the robot)."""
    body = np.asarray(body, dtype=float)
    if ghost_body is None:
        return body
    ghost_body = np.asarray(ghost_body, dtype=float)
    if float(np.linalg.norm(body[:2] - ghost_body[:2])) > GHOST_IN_VIEW_M:
        return body
    return (body + ghost_body) / 2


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
        self.onscreen = ""  # the design whose robot is drawn
        self.closed = False
        self.last_readouts: dict = {}
        self.click_started: float | None = None
        self.last_click_event: float | None = None  # perf_counter() when the last port click reached the server
        self.click_latencies: deque = deque(maxlen=50)  # port click → rebuilt robot handed to the browser, s
        self.frame_times: deque = deque(maxlen=400)
        self.frame_costs: deque = deque(maxlen=400)  # wall seconds per pose update (one atomic block)
        self._last_readout_t = 0.0
        self._last_heightmap_t = 0.0
        self._urdf_cache: dict[str, tuple[str, str]] = {}
        self._urdf_timer: threading.Timer | None = None
        self._submitted = self.editor.design.ports

        scene = client.scene
        # Every tab starts in the light render; the page script's report turns the full one on where the
        # browser has a GPU and draws quickly (app.page). --lite and --full fix the choice.
        self.lite = not cfg.full
        # The heightmap points follow the render until the user sets them: moving them costs software WebGL a
        # third of its frames while a run plays (docs/studio.md), so the light render starts without them.
        self.show_heightmap = not self.lite
        self._heightmap_by_user = False
        self._render_decided = cfg.lite or cfg.full
        self._terrain_drawn = None  # the terrain last drawn, redrawn when the render changes
        self._render_by_user = False
        self.browser: page.PageReport | None = None
        page.configure(scene, self.lite)
        self.robot_view = RobotView(scene, "/robot", material=mesh_material(self.lite))
        # The comparison robot is drawn where it is simulated, translucent over the same ground: drawing it
        # beside the robot would show it on ground it does not walk on (staggered terrain differs across y).
        self.ghost_view = RobotView(scene, "/ghost", opacity=0.45, material=mesh_material(self.lite))
        self.markers = PortMarkers(scene, self.on_port_click)
        self.heightmap_view = HeightmapView(scene)
        client.gui.configure_theme(control_width="large", show_share_button=False)
        self.gui = StudioGui(self, client.gui)
        self.gui.show_module(self.module, self.editor.mirror)
        self._design_changed(submit=False)
        self.show_job(studio.jobs.poll())
        self._body_position = np.zeros(3)
        self._prebuild_scheduled = False
        self._body_pose = None  # (position, wxyz) of the body in the newest frame
        self._view_pending = True  # the default view is set once the browser has reported its camera
        self.reset_view()
        try:
            client.camera.on_update(self._camera_reported)
        except Exception:
            pass

        self.worker = SimWorker(self, self.editor.design, self.terrain_args, self.controller_spec,
                                fps=cfg.fps, name=f"sim-client{client.client_id}")
        self.worker.start()
        page.run_script(client, page.page_script(self.gui.browser_txt._impl.uuid,
                                                 measure_fps=not self._render_decided, shortcuts=True))
        self._apply_pixel_ratio()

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

    def load_design(self, label: str) -> None:
        name = self.gui.design_name_for(label)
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
        self.gui.set_design_entries(options.design_entries())

    def download_urdf(self) -> None:
        from modbot.design.urdf import urdf_string

        design = self.editor.design
        # Named after the design (its saved or shipped name, else its port string), not always the ports.
        name = design.name or design.to_string()
        self.client.send_file_download(f"{name}.urdf", urdf_string(design).encode(), save_immediately=True)

    def _urdf_texts(self, design: Design) -> tuple[str, str]:
        key = design.to_string()
        if key not in self._urdf_cache:
            from modbot.design.urdf import build_urdf, total_mass

            from modbot.design.urdf import urdf_string

            urdf = build_urdf(design)
            text = urdf_string(design)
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
        self.gui.show_finetune(design, self.terrain_args)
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

    def reset_view(self) -> None:
        """The default three-quarter view from behind-left, looking at the robot wherever it is."""
        target = follow_target(self._body_position)
        try:
            with self.client.atomic():
                self.client.camera.position = target + VIEW_OFFSET
                self.client.camera.look_at = target
            self._view_pending = False
        except Exception:
            pass  # the browser has not reported its camera yet: set when it does (_camera_reported)

    def _camera_reported(self, camera) -> None:
        if self._view_pending:
            self.reset_view()

    def protocol_run(self) -> None:
        self.worker.submit("protocol")

    def protocol_progress(self, protocol) -> None:
        self.gui.show_protocol(protocol)

    def set_ghost_blind(self, on: bool) -> None:
        self.worker.submit("ghost_blind", bool(on))

    def set_heightmap_visible(self, on: bool, by_user: bool = True) -> None:
        if by_user:
            self._heightmap_by_user = True
        elif self.show_heightmap == bool(on):
            return
        self.show_heightmap = bool(on)
        self.worker.submit("call", lambda w: self.heightmap_view.set_visible(self.show_heightmap), _Sink())

    def set_blind(self, on: bool) -> None:
        self.worker.submit("blind", bool(on))

    def set_terrain(self, name: str, height_cm: float, seed: float) -> None:
        """Rebuild on another terrain; a value that is refused puts the widgets back to what is running."""
        try:
            self._set_terrain(name, height_cm, seed)
        except ValueError:
            self.gui.show_terrain(*self.terrain_args)
            raise

    def _set_terrain(self, name: str, height_cm: float, seed: float) -> None:
        names = options.terrain_names()
        if name not in names:
            raise ValueError(f"terrain {name!r}: not in terrains/; available: {', '.join(names)}")
        height = options.check_height_cm(height_cm)
        try:
            seed_i = int(seed)
        except (TypeError, ValueError):
            raise ValueError(f"seed {seed!r}: must be a whole number") from None
        if seed_i != seed or seed_i < 0:
            raise ValueError(f"seed {seed!r}: must be a whole number ≥ 0")
        self.terrain_args = (name, height, seed_i)
        self.gui.show_finetune(self.editor.design, self.terrain_args)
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

    # --- View: render quality, the page's reports, shortcuts and links ---------------------------------------
    def set_lite(self, lite: bool, by_user: bool = False) -> None:
        lite = bool(lite)
        if by_user:
            self._render_by_user = self._render_decided = True
        if lite != self.lite:
            self.lite = lite
            page.configure(self.client.scene, lite)
            self._apply_pixel_ratio()
            for view in (self.robot_view, self.ghost_view):
                view.set_material(mesh_material(lite))
            if self._terrain_drawn is not None:
                self.terrain_built(self._terrain_drawn)
            if not self._heightmap_by_user:
                self.set_heightmap_visible(not lite, by_user=False)
                self.gui.show_heightmap_choice(not lite)
        self.gui.show_lite(lite)

    @property
    def heightmap_hz(self) -> float:
        return HEIGHTMAP_HZ_LITE if self.lite else HEIGHTMAP_HZ_FULL

    def _apply_pixel_ratio(self) -> None:
        page.run_script(self.client, page.pixel_ratio_script(page.LITE_PIXEL_RATIO if self.lite else None))

    def page_report(self, text: str) -> None:
        """A line from the page script (app.page): renderer / frame rate, link parameters or a shortcut key."""
        report = page.parse_report(text)
        if report is None:
            return
        try:
            if report.key:
                self.shortcut(report.key)
                return
            if report.port:
                self.on_port_click(report.port)
                return
            if report.phase == "initial":
                self.browser = report
                if report.query:
                    self.apply_link(report.query)
            elif report.fps is not None:
                self.browser = report
            self._decide_render(report)
        finally:
            if self.browser is not None:
                fps = f" · {self.browser.fps:.0f} fps" if self.browser.fps is not None else ""
                kind = " (software)" if self.browser.software else ""
                self.gui.show_browser(f"{self.browser.renderer[:60]}{kind}{fps}")

    def _decide_render(self, report) -> None:
        if report.phase == "recheck":  # the full render was turned on by itself: is it quick enough?
            if not self.lite and not self._render_by_user and report.slow:
                self.set_lite(True)
                self.notify("Switched to the light render", f"{report.reason()} with shadows and the environment "
                            "map on; they are off now, and the view is drawn at half resolution (View → Light "
                            "render).", "info")
            return
        if self._render_decided:
            return
        if report.software or report.slow:
            self._render_decided = True
            self.set_lite(True)
            self.notify("Light render", f"{report.reason()}: shadows and the environment map stay off and the view "
                        "is drawn at half resolution, so the studio stays quick (View → Light render to change).",
                        "info")
        elif report.fps is not None:
            self._render_decided = True
            self.set_lite(False)
            page.run_script(self.client, page.page_script(self.gui.browser_txt._impl.uuid, measure_fps=True,
                                                          shortcuts=False, phase="recheck"))

    def shortcut(self, key: str) -> None:
        if key == "space":
            self.worker.submit("toggle")
        elif key == "r":
            self.worker.submit("reset")
        elif key == "z":
            self.undo()
        elif key == "y":
            self.redo()

    def apply_link(self, query: str) -> None:
        """``?design=...&terrain=...&height=...&seed=...``: open that design on that terrain."""
        try:
            params = page.link_parameters(query)
            if "design" in params:
                design = options.resolve_one_design(params["design"])
                with self.lock:
                    self.editor.load(design)
                self._design_changed()
            if {"terrain", "height", "seed"} & set(params):
                name, height, seed = self.terrain_args
                try:
                    seed = int(params.get("seed", seed))
                except ValueError:
                    raise ValueError(f"link seed {params['seed']!r}: must be a whole number") from None
                self.set_terrain(params.get("terrain", name), params.get("height", height), seed)
                self.gui.show_terrain(*self.terrain_args)
        except (DesignError, ValueError, FileNotFoundError) as err:
            self.notify("Link: not done", f"{err}; the studio opened with its defaults", "warning")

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

    def finetune_config(self, iterations: int) -> dict:
        """The ``finetune`` preset on the editor's design and the Run tab's terrain."""
        if int(iterations) < 1:
            raise ValueError(f"iterations {iterations}: must be at least 1")
        config = options.finetune_preset()
        if not config:
            raise ValueError("the trainer's finetune preset is not installed (modbot/train/presets/finetune.yaml)")
        init = config.get("init_checkpoint")
        if not init or not Path(init).is_file():
            raise FileNotFoundError(f"the shipped policy {init} is missing: nothing to fine-tune")
        config.update(designs=[self.editor.design.to_string()], terrains=[self.terrain_args[0]],
                      iterations=int(iterations), seed=int(self.terrain_args[2]))
        return config

    def start_finetune(self, iterations: int) -> None:
        from app.jobs import JobError

        config = self.finetune_config(iterations)
        name = f"finetune-{config['designs'][0]}-{time.strftime('%Y%m%d-%H%M%S')}"
        try:
            status = self.studio.jobs.start(config, name=name)
        except JobError as err:
            self.notify("Fine-tune not started", str(err))
            return
        self.finetuned_from = config["init_checkpoint"]
        self.notify("Fine-tune started", f"{status.name}: the shipped policy on {config['designs'][0]}, "
                    f"{config['terrains'][0]}, {iterations} iterations", "success")
        self.studio.broadcast_job()

    def compare_with_shipped(self) -> None:
        """The finished job's policy on the robot, the shipped policy on the ghost (Run tab)."""
        status = self.studio.jobs.poll()
        if status is None or status.state != "done" or not status.checkpoint:
            raise ValueError("no finished training job to compare")
        shipped = options.finetune_preset().get("init_checkpoint")
        opts = self.controller_options()
        labels = {spec: label for label, spec in opts.items()}
        result = options.label_for_spec(status.checkpoint, opts)
        if result not in opts:
            raise ValueError(f"the job's checkpoint {status.checkpoint} is not in the controller list")
        self.set_controller(result)
        ghost = options.label_for_spec(shipped, opts) if shipped else options.TRIPOD
        self.set_compare(True, ghost if ghost in opts else labels.get(options.TRIPOD, options.TRIPOD))
        self.gui.compare.value = True
        self.notify("Compare", f"robot: {result}; ghost: {ghost}. Run tab → Protocol run.", "info")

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
        if slot == "main" and not self._prebuild_scheduled:
            # Once the first robot is on screen, make every other link hidden in the background (app.scene).
            self._prebuild_scheduled = True
            timer = threading.Timer(1.5, lambda: self.closed or self.worker.submit(
                "call", lambda w: self.robot_view.prebuild(), _Sink()))
            timer.daemon = True
            timer.start()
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
        self._terrain_drawn = terrain
        draw_terrain(self.client.scene, terrain, grid=not self.lite, material=mesh_material(self.lite))

    def frame(self, f: Frame) -> None:
        now = time.perf_counter()
        self._body_pose = (f.positions[0], f.wxyz[0])
        self._body_position = view_centre(f.positions[0], None if f.ghost_positions is None else f.ghost_positions[0])
        with self.client.atomic():
            self.robot_view.update(f.positions, f.wxyz)
            if not f.readouts["playing"]:  # hidden while playing; posed again by the frame sent on pausing
                self.markers.follow(f.positions[0], f.wxyz[0])
            if f.ghost_positions is not None and self.ghost_view.frames:
                self.ghost_view.update(f.ghost_positions, f.ghost_wxyz)
            # The browser redraws the points and re-renders the readouts' markdown on every change: at "max"
            # every frame has a new step, so both are rate-limited (HEIGHTMAP_HZ_*; 5 Hz) to leave software
            # WebGL its frames.
            if f.new_step and self.show_heightmap and (now - self._last_heightmap_t >= 1 / self.heightmap_hz
                                                       or not f.readouts["playing"]):
                self._last_heightmap_t = now
                self.heightmap_view.update(f.state, f.heightmap, f.blind)
            if self.follow:
                self._follow_camera(self._body_position)
            if f.new_step and (now - self._last_readout_t > 0.2 or not f.readouts["playing"]):
                self.gui.show_readouts(f.readouts)
                self._last_readout_t = now
        self.last_readouts = f.readouts
        self.frame_times.append(now)
        self.frame_costs.append(time.perf_counter() - now)

    def _follow_camera(self, body_position) -> None:
        """Keep the camera's look-at point on the robot, keeping the user's viewing direction and distance.

        The new pose is computed from the robot's position, not by adding the robot's motion to the camera's:
        the browser echoes its camera back with a delay, so added increments were overwritten by stale poses
        and the camera fell behind until the robot left the frame. Only the view vector (position − look-at)
        is taken from the camera, and that is the same in a stale echo."""
        target = follow_target(body_position)
        try:
            camera = self.client.camera
            look = np.asarray(camera.look_at, dtype=float)
            if float(np.linalg.norm(target - look)) < 0.005:
                return
            view = np.asarray(camera.position, dtype=float) - look
            if not np.all(np.isfinite(view)) or float(np.linalg.norm(view)) < 1e-3:
                view = VIEW_OFFSET
            camera.position = target + view  # viser moves look_at by the same offset: it lands on the target
        except Exception:
            pass  # no camera reported yet

    def controller_changed(self, slot: str, spec: str) -> None:
        if slot == "main":
            self.controller_spec = spec
        else:
            self.ghost_spec = spec
        self.gui.set_controller_options(self.controller_options(), self.controller_spec, self.ghost_spec)

    def playing_changed(self, playing: bool) -> None:
        if not playing and self._body_pose is not None:
            self.markers.follow(*self._body_pose)
        self.markers.set_visible(not playing)  # the port markers are for editing; a run hides them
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

