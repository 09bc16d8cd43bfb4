"""9. ``python -m app.bench``: figures of the studio's live loop with one connected browser tab.

It starts a studio in this process as a user would (no ``--lite``: the tab picks its render from what the page
reports), connects headless Chromium through Playwright (the browser renders the scene, as a laptop's without a
GPU driver would, through software WebGL), and measures:

- ``page_load_to_robot_on_screen_s``: from ``page.goto`` to the first robot drawn (goal <= 2 s), and
  ``render_chosen``: the renderer the page reported and whether the light render was kept (goal: yes);
- ``browser_render_fps_playing``: the page's frame rate while a run plays (goal >= 20 fps at 1x);

- ``realtime``: simulated seconds per wall second at the 1× setting with the controller in the loop (should be
  1.0: the loop paces itself), and the pose-stream rate: pose sets the server sent per second (goal ≥ 30 Hz)
  (and the browser's own render rate, which software WebGL on a small CPU keeps low);
- ``max_speed``: simulated seconds per wall second at the "max" setting (still streaming poses): the margin
  (goal >= 3);
- ``port_click``: from a mouse click on a port marker to the rebuilt robot on screen (the browser's DOM shows
  the new design, which viser delivers in the same atomic message batch as the robot's scene nodes, plus two
  animation frames; goal: median <= 0.5 s), split into the click reaching the server, and the server's part
  (click event → rebuilt robot flushed to the websocket); the rest is the browser applying and rendering it.

Results are printed and written to ``bench/results/app.json`` (``--out`` to change), with the machine's load
average before and after: on a shared machine the figures are those of a loaded one.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import statistics
import sys
import time
from pathlib import Path

from modbot import files

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-unsafe-swiftshader"]
FPS_PROBE = ("new Promise(r => { let n = 0; const t0 = performance.now(); function f() { n++; "
             "if (performance.now() - t0 < 2000) requestAnimationFrame(f); else r(n / 2); } "
             "requestAnimationFrame(f); })")
VIEWPORT = {"width": 1024, "height": 640}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rate(times, t0: float, t1: float) -> float:
    n = sum(1 for t in times if t0 <= t <= t1)
    return n / (t1 - t0) if t1 > t0 else 0.0


def _play(session, page, speed: float, seconds: float, probe_fps: bool = True) -> dict:
    w = session.worker
    session.worker.submit("reset")
    session.set_speed(speed)
    w.call(lambda w: None)
    sim0 = w.call(lambda w: w.t)
    wall0 = time.perf_counter()
    w.submit("play")
    # The browser's frame rate while the run plays (the FPS probe takes 2 s of the window).
    time.sleep(min(1.0, seconds / 3))
    fps_playing = page.evaluate(FPS_PROBE) if probe_fps else None
    time.sleep(max(0.0, seconds - (time.perf_counter() - wall0)))
    w.submit("pause")
    sim1 = w.call(lambda w: w.t)
    wall1 = time.perf_counter()
    fps = page.evaluate(FPS_PROBE) if probe_fps else None
    costs = [c for t, c in zip(session.frame_times, session.frame_costs) if wall0 <= t <= wall1]
    steps = [(t, s) for t, s in list(w.stats.step_times) if wall0 <= t <= wall1]
    # The loop's pace: simulated time between the first and last control step of the window over the wall time
    # between them (the window's ends would add up to one 1/12 s step of quantisation).
    pace = (steps[-1][1] - steps[0][1]) / (steps[-1][0] - steps[0][0]) if len(steps) > 2 else float("nan")
    return {
        "speed_setting": "max" if math.isinf(speed) else speed,
        "wall_s": round(wall1 - wall0, 3),
        "sim_s": round(sim1 - sim0, 3),
        "sim_s_per_wall_s": round(pace, 3),
        "sim_s_per_wall_s_window": round((sim1 - sim0) / (wall1 - wall0), 3),
        "pose_updates_per_s": round(_rate(session.frame_times, wall0, wall1), 1),
        "pose_update_cost_ms_median": round(1000 * statistics.median(costs), 2) if costs else None,
        "distance_m": round(session.last_readouts.get("distance", float("nan")), 3),
        "links_streamed": len(session.robot_view.frames),
        "browser_render_fps_playing": fps_playing,
        "browser_render_fps_after": fps,
    }


def _click_latency(session, page, clicks: int) -> dict:
    from app.projection import project_for_camera

    total, server, arrival = [], [], []
    for i in range(clicks):
        module = "wheel" if i % 2 == 0 else "leg"
        session.select_module(module)
        expected = ("lwllll" if module == "wheel" else "llllll")
        cam = session.client.camera
        u, v = project_for_camera(session.port_marker_world(2), cam)
        box = page.locator("canvas").first.bounding_box()
        n_server = len(session.click_latencies)
        session.last_click_event = None
        t0 = time.perf_counter()
        page.mouse.click(box["x"] + u * box["width"] / cam.image_width,
                         box["y"] + v * box["height"] / cam.image_height)
        page.wait_for_function("t => document.body.innerText.includes(t)", arg=f"Robot on screen: {expected}",
                               timeout=20000)
        page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
        total.append(time.perf_counter() - t0)
        deadline = time.time() + 5
        while len(session.click_latencies) == n_server and time.time() < deadline:
            time.sleep(0.01)
        if len(session.click_latencies) > n_server:
            server.append(session.click_latencies[-1])
        if session.last_click_event is not None:
            arrival.append(session.last_click_event - t0)
        time.sleep(0.3)

    def summary(xs):
        xs = sorted(1000 * x for x in xs)
        return {"median_ms": round(statistics.median(xs), 1), "max_ms": round(xs[-1], 1),
                "min_ms": round(xs[0], 1), "n": len(xs)} if xs else None

    return {"click_to_screen": summary(total), "browser_click_to_server_event": summary(arrival),
            "server_click_to_flush": summary(server)}


def run(out: Path, seconds: float = 6.0, clicks: int = 8, design: str = "llllll", terrain: str = "stairs",
        height_cm: float = 10.0, controller: str = "tripod", policies: tuple[str, ...] = (),
        fps: float | None = None) -> dict:
    """``fps``: the studio's pose stream rate (default: the studio's own, ``StudioConfig.fps``)."""
    if not os.path.exists(CHROMIUM):
        raise SystemExit(f"app.bench: {CHROMIUM} is absent (apt-get install -y chromium chromium-driver); "
                         "the benchmark needs one connected browser tab")
    from playwright.sync_api import sync_playwright

    from app.server import Studio, StudioConfig
    from modbot.train.environment import bench_machine

    # No --lite: the studio picks the render from what the page reports, as for a user.
    studio = Studio(StudioConfig(port=_free_port(), design=design, terrain=terrain, height_cm=height_cm,
                                 checkpoint=controller, **({} if fps is None else {"fps": fps})))
    load_before = os.getloadavg()
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
            page = browser.new_page(viewport=VIEWPORT)
            t_load = time.perf_counter()
            page.goto(studio.url)
            page.wait_for_function("t => document.body.innerText.includes(t)", arg=f"Robot on screen: {design}",
                                   timeout=60000)
            page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
            first_robot_s = time.perf_counter() - t_load
            session = studio.wait_for_session(60)
            deadline = time.time() + 20
            while time.time() < deadline and (session.browser is None or session.browser.fps is None):
                time.sleep(0.1)  # the page's renderer / frame-rate report decides the render
            time.sleep(0.5)
            report = session.browser
            results = {
                "benchmark": "app live loop, one connected browser tab (headless Chromium, software WebGL)",
                "design": design, "terrain": f"{terrain} {height_cm:g} cm", "controller": session.controller_spec,
                "machine": bench_machine(),
                "load_average_1min_before": round(load_before[0], 2),
                "fps_target": studio.config.fps,
                "browser": f"headless Chromium {browser.version}, viewport {VIEWPORT['width']}x{VIEWPORT['height']}",
                "page_load_to_robot_on_screen_s": round(first_robot_s, 3),
                "render_chosen": {"lite": session.lite, "renderer": report.renderer if report else None,
                                  "software": report.software if report else None,
                                  "reported_fps": round(report.fps, 1) if report and report.fps else None},
                "browser_render_fps_idle": page.evaluate(FPS_PROBE),
                "port_click": _click_latency(session, page, clicks),
                "realtime": _play(session, page, 1.0, seconds),
                "max_speed": _play(session, page, math.inf, seconds),
            }
            for spec in policies:  # the same loop with a learned policy in it
                session.worker.submit("controller", spec)
                got = session.worker.call(lambda w: w.main.spec, timeout=60)
                entry = {"controller": got}
                if got != spec:
                    entry["error"] = "the checkpoint could not control the design (fell back); not measured"
                else:
                    entry.update(realtime=_play(session, page, 1.0, seconds),
                                 max_speed=_play(session, page, math.inf, seconds))
                results.setdefault("policies", []).append(entry)
            browser.close()
    finally:
        studio.stop()
    rt, mx = results["realtime"], results["max_speed"]
    measured = [(results["controller"], rt, mx)] + [(p["controller"], p["realtime"], p["max_speed"])
                                                    for p in results.get("policies", []) if "realtime" in p]
    clicks = results["port_click"]["click_to_screen"]
    results["goals"] = {
        "robot on screen <= 2 s after page load": results["page_load_to_robot_on_screen_s"] <= 2.0,
        "port click -> rebuilt robot on screen <= 0.5 s (median)": bool(clicks) and clicks["median_ms"] <= 500,
        "browser >= 20 fps while a run plays (1x)": (rt["browser_render_fps_playing"] or 0) >= 20,
        "one client >= 3x real time at max": mx["sim_s_per_wall_s"] >= 3.0,
        "software WebGL detected -> light render": bool(results["render_chosen"]["lite"]),
    }
    results["load_average_1min_after"] = round(os.getloadavg()[0], 2)
    for name, r, m in measured:
        tag = "tripod" if name == "tripod" else "policy"
        results["goals"].update({
            f"{tag}: real-time pace >= 0.98 sim s / wall s": r["sim_s_per_wall_s"] >= 0.98,
            f"{tag}: capacity >= 2 sim s / wall s (margin over 1.0)": m["sim_s_per_wall_s"] >= 2.0,
            f"{tag}: pose updates >= 30 Hz at 1x": r["pose_updates_per_s"] >= 30,
        })
    results["date"] = time.strftime("%Y-%m-%d %H:%M:%S")
    out.parent.mkdir(parents=True, exist_ok=True)
    files.write_text(out, json.dumps(results, indent=2) + "\n")
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app.bench", description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "bench" / "results" / "app.json"))
    parser.add_argument("--seconds", type=float, default=6.0, help="wall seconds per play measurement")
    parser.add_argument("--clicks", type=int, default=8, help="port clicks timed")
    parser.add_argument("--design", default="llllll")
    parser.add_argument("--controller", default="tripod", help="tripod or a checkpoint path")
    parser.add_argument("--policy", action="append", default=None,
                        help="also measure with this checkpoint in the loop (repeatable; default: the newest "
                             "checkpoint in checkpoints/, if any)")
    parser.add_argument("--fps", type=float, default=None, help="the studio's pose stream rate, Hz (default: the "
                        "studio's default)")
    args = parser.parse_args(argv)
    if args.policy is None:
        from app.options import checkpoints

        found = checkpoints()
        args.policy = [str(found[0])] if found else []
    results = run(Path(args.out), args.seconds, args.clicks, args.design, controller=args.controller,
                  policies=tuple(args.policy), fps=args.fps)
    print(json.dumps(results, indent=2))
    print(f"wrote {args.out}")
    return 0 if all(results["goals"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
