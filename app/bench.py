"""9. ``python -m app.bench``: figures of the studio's live loop with one connected browser tab.

It starts a studio in this process (lite render), connects headless Chromium through Playwright (the browser
renders the scene, as a user's would, through software WebGL), and measures:

- ``realtime``: simulated seconds per wall second at the 1× setting with the controller in the loop (should be
  1.0: the loop paces itself), and the pose-stream rate: pose sets the server sent per second (goal ≥ 30 Hz)
  (and the browser's own render rate, which software WebGL on a small CPU keeps low);
- ``max_speed``: simulated seconds per wall second at the "max" setting (still streaming poses): the margin;
- ``port_click``: from a mouse click on a port marker to the rebuilt robot on screen (the browser's DOM shows
  the new design, which viser delivers in the same atomic message batch as the robot's scene nodes, plus two
  animation frames), split into the click reaching the server, and the server's part (click event → rebuilt
  robot flushed to the websocket); the rest is the browser applying and rendering it.

Results are printed and written to ``bench/results/app.json`` (``--out`` to change).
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
    time.sleep(seconds)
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
        height_cm: float = 10.0, controller: str = "tripod", policies: tuple[str, ...] = ()) -> dict:
    if not os.path.exists(CHROMIUM):
        raise SystemExit(f"app.bench: {CHROMIUM} is absent (apt-get install -y chromium chromium-driver); "
                         "the benchmark needs one connected browser tab")
    from playwright.sync_api import sync_playwright

    from app.server import Studio, StudioConfig
    from modbot.train.environment import bench_machine

    studio = Studio(StudioConfig(port=_free_port(), lite=True, design=design, terrain=terrain,
                                 height_cm=height_cm, checkpoint=controller))
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
            page = browser.new_page(viewport=VIEWPORT)
            page.goto(studio.url)
            session = studio.wait_for_session(60)
            page.wait_for_function("document.body.innerText.includes('Robot on screen')", timeout=30000)
            time.sleep(1.0)
            results = {
                "benchmark": "app live loop, one connected browser tab (headless Chromium, software WebGL)",
                "design": design, "terrain": f"{terrain} {height_cm:g} cm", "controller": session.controller_spec,
                "machine": bench_machine(),
                "fps_target": studio.config.fps,
                "browser": f"headless Chromium {browser.version}, viewport {VIEWPORT['width']}x{VIEWPORT['height']}",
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
    results["goals"] = {}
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
    args = parser.parse_args(argv)
    if args.policy is None:
        from app.options import checkpoints

        found = checkpoints()
        args.policy = [str(found[0])] if found else []
    results = run(Path(args.out), args.seconds, args.clicks, args.design, controller=args.controller,
                  policies=tuple(args.policy))
    print(json.dumps(results, indent=2))
    print(f"wrote {args.out}")
    return 0 if all(results["goals"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
