"""8. Wiring: the viser server, one ``Session`` per browser tab, the training-job ticker, and the CLI.

``modbot-serve [--host 127.0.0.1] [--port 8080] [--design NAME|STRING] [--terrain NAME] [--height-cm H]
[--checkpoint PATH] [--max-sessions N] [--lite | --full]`` starts the studio and prints its URL. Defaults: loopback
only, the hexapod, stairs at 10 cm, the shipped ``checkpoints/modbot-wide.pt`` (else the newest checkpoint
there, else the tripod baseline), 4 live simulations, and per tab the render its browser can draw quickly
(``app.page``); ``--lite`` always turns shadows, the environment map and the ground grid off (and draws with the
toon material), ``--full`` always on.

Everything is per client (``client.scene`` / ``client.gui`` from ``server.on_client_connect``); only the
training job is shared, so every tab shows it and a reload finds it again. viser silently moves to the next
free port when the asked one is busy: ``Studio.port`` reads the real one back.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from app import options
from app.jobs import JobManager, trainer_command
from app.origin import OriginPolicy, guarded_handshake, is_loopback, parse_origin
from app.session import Session, SessionLimit
from modbot import paths


@dataclass
class StudioConfig:
    host: str = "127.0.0.1"
    port: int = 8080
    design: str = options.DEFAULT_DESIGN
    terrain: str = options.DEFAULT_TERRAIN
    height_cm: float = options.DEFAULT_HEIGHT_CM
    seed: int = 0
    checkpoint: str | None = None  # None: checkpoints/modbot-wide.pt, else the newest there, else tripod
    max_sessions: int = 4
    lite: bool = False  # always the light render (no probe)
    full: bool = False  # always the full render (no probe)
    fps: float = 40.0
    runs_dir: str | None = None  # training runs; default MODBOT_HOME/runs/app
    allow_origins: tuple[str, ...] = ()  # web origins besides the studio's own (a proxy in front of it)
    allow_remote: bool = False  # listen on a non-loopback --host: the studio then has no login, say so


class Studio:
    def __init__(self, config: StudioConfig | None = None, job_command=trainer_command):
        import viser

        self.config = cfg = config or StudioConfig()
        # Fail fast, before any browser connects, on arguments that cannot work.
        self.initial_design = options.resolve_one_design(cfg.design)
        if cfg.terrain not in options.terrain_names():
            raise ValueError(f"--terrain {cfg.terrain!r}: not in {paths.terrains_dir()}; "
                             f"available: {', '.join(options.terrain_names())}")
        try:
            options.check_height_cm(cfg.height_cm)
        except ValueError as err:
            raise ValueError(f"--height-cm: {err}") from None
        if not is_loopback(cfg.host) and not cfg.allow_remote:
            raise ValueError(f"--host {cfg.host}: the studio has no login, and every machine that reaches "
                             f"{cfg.host} could drive it and start training jobs; add --allow-remote to listen there "
                             "anyway (on a trusted network only), or keep the default 127.0.0.1")
        for origin in cfg.allow_origins:
            parse_origin(origin)  # ValueError naming the bad --allow-origin
        runs_dir = Path(cfg.runs_dir) if cfg.runs_dir else paths.home() / "runs" / "app"
        self.jobs = JobManager(runs_dir, command=job_command)
        if cfg.checkpoint in (None, ""):
            self.initial_controller = options.default_controller()
        elif cfg.checkpoint == options.TRIPOD:
            self.initial_controller = options.TRIPOD
        else:
            if not Path(cfg.checkpoint).is_file():
                raise FileNotFoundError(f"--checkpoint {cfg.checkpoint}: no such file")
            self.initial_controller = str(cfg.checkpoint)
        # Warm what every tab's first robot needs (link meshes, the URDF file PyBullet loads), so the first page
        # load does not pay for it.
        from app.scene import link_meshes
        from modbot.sim.simulator import urdf_path

        link_meshes(self.initial_design)
        urdf_path(self.initial_design)
        self.limit = SessionLimit(cfg.max_sessions)
        self.sessions: dict[int, Session] = {}
        self._waiting: dict[int, object] = {}
        self._lock = threading.RLock()
        self.origins = OriginPolicy(cfg.host, cfg.allow_origins, port=lambda: self.port, remote=cfg.allow_remote)
        with guarded_handshake(self.origins) as guard:
            self.server = viser.ViserServer(host=cfg.host, port=cfg.port, label="modbot studio", verbose=False)
        if not guard["installed"]:  # fail closed: a studio without the check is open to every web page
            self.server.stop()
            raise RuntimeError("the studio could not install its Origin/Host check on viser's server (an "
                               "unexpected viser version?); refusing to serve without it")
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self._stop = threading.Event()
        self._last_job_key = None
        self._ticker = threading.Thread(target=self._tick, name="job-ticker", daemon=True)
        self._ticker.start()

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = self.config.host
        shown = "localhost" if host in ("127.0.0.1", "0.0.0.0", "::") else host
        return f"http://{shown}:{self.port}"

    # --- clients ---------------------------------------------------------------------------------------------------
    def _on_connect(self, client) -> None:
        try:
            if self.limit.acquire(client.client_id):
                self._open(client)
            else:
                with self._lock:
                    self._waiting[client.client_id] = client
                pos = self.limit.position(client.client_id)
                client.gui.add_markdown(
                    f"### The studio is full\n{self.limit.max_sessions} live simulations are running "
                    f"(the server's limit, `--max-sessions`). This tab is number {pos} in the queue and starts "
                    "by itself when another tab closes.")
                client.add_notification("Studio full", f"{self.limit.max_sessions} live simulations already run; "
                                        "this tab waits for a free slot.", color="yellow")
        except Exception as err:
            traceback.print_exc()
            with self._lock:
                self.sessions.pop(client.client_id, None)
            self.limit.release(client.client_id)
            try:
                client.add_notification("Studio error", f"could not open this tab's session: {err}", color="red")
            except Exception:
                pass

    def _open(self, client) -> None:
        session = Session(client, self)
        with self._lock:
            self.sessions[client.client_id] = session

    def _on_disconnect(self, client) -> None:
        with self._lock:
            session = self.sessions.pop(client.client_id, None)
            self._waiting.pop(client.client_id, None)
        if session is not None:
            session.close()
        promoted = self.limit.release(client.client_id)
        if promoted is not None:
            with self._lock:
                waiting = self._waiting.pop(promoted, None)
            if waiting is not None:
                try:
                    waiting.gui.reset()
                    self._open(waiting)
                    waiting.add_notification("Studio ready", "a slot was freed: this tab has its simulation now",
                                             color="green")
                except Exception:
                    traceback.print_exc()
                    self.limit.release(promoted)

    def session_list(self) -> list[Session]:
        with self._lock:
            return list(self.sessions.values())

    def wait_for_session(self, timeout: float = 30.0, count: int = 1) -> Session:
        """The newest session once ``count`` exist and its first robot is on screen (tests, benchmark)."""
        deadline = time.time() + timeout
        while time.time() < deadline:
            sessions = self.session_list()
            if len(sessions) >= count and sessions[-1].worker.ready.wait(0.05) and sessions[-1].onscreen:
                return sessions[-1]
            time.sleep(0.05)
        raise TimeoutError(f"no browser session within {timeout} s")

    # --- shared state ----------------------------------------------------------------------------------------------
    def refresh_design_lists(self) -> None:
        for s in self.session_list():
            s.refresh_design_list()

    def broadcast_job(self) -> None:
        status = self.jobs.poll()
        key = None if status is None else (status.run_dir, status.state, status.iteration, len(status.history),
                                           status.phase)
        finished_now = status is not None and status.state == "done" and \
            (self._last_job_key is None or self._last_job_key[:2] != key[:2])
        new_state = (self._last_job_key or (None, None))[:2] != (key or (None, None))[:2]
        self._last_job_key = key
        runs = self.jobs.runs() if new_state else None  # a job started or ended: its folder list changed
        for s in self.session_list():
            try:
                s.show_job(status)
                if runs is not None:
                    s.gui.show_job_runs(runs)
                if finished_now:
                    s.refresh_controllers()
                    s.notify("Training finished", f"{status.name}: checkpoint {status.checkpoint} is in the "
                             "controller list", "success")
            except Exception:
                traceback.print_exc()

    def _tick(self) -> None:
        while not self._stop.wait(1.0):
            try:
                status = self.jobs.poll()
                key = None if status is None else (status.run_dir, status.state, status.iteration,
                                                   len(status.history), status.phase)
                if key != self._last_job_key or (status is not None and status.state == "running"):
                    self.broadcast_job()
            except Exception:
                traceback.print_exc()

    def stop(self) -> None:
        self._stop.set()
        try:
            self.jobs.shutdown()  # first: a session that fails to close must not leave the trainer running
        finally:
            for s in self.session_list():
                try:
                    s.close()
                except Exception:
                    traceback.print_exc()
            self.server.stop()


# --- CLI -----------------------------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="interface to listen on (default: loopback only; "
                        "any other needs --allow-remote)")
    parser.add_argument("--allow-remote", action="store_true",
                        help="allow a --host other than loopback (0.0.0.0: every network): anyone who reaches it "
                             "can use the studio, it has no login")
    parser.add_argument("--allow-origin", action="append", default=[], metavar="URL",
                        help="also accept pages from this web origin, e.g. https://studio.example.org when a proxy "
                             "serves the studio there; repeatable (default: only the studio's own address)")
    parser.add_argument("--port", type=int, default=8080, help="port (default 8080; the next free one if busy)")
    parser.add_argument("--design", default=options.DEFAULT_DESIGN,
                        help="start design: a name in designs/, a group (its first design) or a port string "
                             "(default: llllll, the hexapod)")
    parser.add_argument("--terrain", default=options.DEFAULT_TERRAIN, help="terrain name in terrains/ (default stairs)")
    parser.add_argument("--height-cm", type=float, default=options.DEFAULT_HEIGHT_CM,
                        help="feature height, 0-20 cm (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="terrain and start seed")
    parser.add_argument("--checkpoint", default=None,
                        help="policy checkpoint (.pt) or 'tripod' (default: checkpoints/modbot-wide.pt, else the "
                        "newest in checkpoints/, else tripod)")
    parser.add_argument("--max-sessions", type=int, default=4, help="live simulations at once (default 4)")
    render = parser.add_mutually_exclusive_group()
    render.add_argument("--lite", action="store_true", help="always the light render: no shadows, grid or environment "
                        "map (default: chosen per tab from the browser's WebGL renderer and frame rate)")
    render.add_argument("--full", action="store_true", help="always the full render, even under software WebGL")
    parser.add_argument("--fps", type=float, default=40.0, help="pose stream rate, Hz (default 40)")
    parser.add_argument("--runs-dir", default=None, help="where training jobs write (default MODBOT_HOME/runs/app)")


def config_from_args(args: argparse.Namespace) -> StudioConfig:
    return StudioConfig(host=args.host, port=args.port, design=args.design, terrain=args.terrain,
                        height_cm=args.height_cm, seed=args.seed, checkpoint=args.checkpoint,
                        max_sessions=args.max_sessions, lite=args.lite, full=args.full, fps=args.fps,
                        runs_dir=args.runs_dir, allow_origins=tuple(args.allow_origin), allow_remote=args.allow_remote)


def serve(args: argparse.Namespace) -> int:
    from modbot.design.design import DesignError
    from modbot.terrain import TerrainError

    from modbot.cli import stop_on_sigterm

    stop_on_sigterm()  # a service manager's or kill's SIGTERM stops the studio and its training job as Ctrl-C does
    try:
        studio = Studio(config_from_args(args))
    except (DesignError, TerrainError, ValueError, FileNotFoundError) as err:
        print(f"modbot-serve: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    try:
        if not is_loopback(args.host):
            print(f"modbot-serve: warning: listening on {args.host}: anyone who can reach this machine can drive "
                  "the studio and start training jobs (it has no login)", file=sys.stderr)
        for name in studio.jobs.stopped_orphans:
            print(f"modbot-serve: stopped training job {name}, left running by an earlier server", file=sys.stderr)
        print(f"modbot studio: {studio.url}  (design {studio.initial_design.to_string()}, terrain "
              f"{args.terrain} {args.height_cm:g} cm, controller {studio.initial_controller}; Ctrl-C stops)",
              flush=True)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        import signal

        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second SIGTERM must not cut the clean-up short
        studio.stop()
    return 0

