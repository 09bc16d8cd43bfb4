"""End-to-end: the Run tab's camera, blindfolds and terrain widgets in headless Chromium."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from app import options
from app.projection import project_for_camera
from modbot import paths
from test_studio_browser import page_shows, wait_for

pytestmark = pytest.mark.browser
SHIPPED = paths.checkpoints_dir() / "modbot-paper.pt"


def in_view(session, point, margin: float = 0.0) -> bool:
    """Whether a world point projects inside the tab's canvas (the browser's own report of its camera)."""
    cam = session.client.camera
    uv = project_for_camera(point, cam)
    if uv is None:
        return False
    u, v = uv
    mu, mv = margin * cam.image_width, margin * cam.image_height
    return mu <= u <= cam.image_width - mu and mv <= v <= cam.image_height - mv


def body_position(session) -> np.ndarray:
    return session.worker.call(lambda w: np.array(w.main.state[:3]))


def slider_input(page, handle):
    """The number box beside a viser slider (found through its label, whose ``for`` is the slider's uuid)."""
    return page.locator(f"xpath=//label[@for='{handle._impl.uuid}']/ancestor::div[.//input][1]"
                        "//input[not(@type='hidden')]").last


def test_camera_follows_a_fast_run_and_reset_view(tab):
    """30 s of the shipped policy at "max" on flat ground (several metres per second): the camera keeps up."""
    page, session = tab
    page.get_by_role("tab", name="Run").click()
    session.set_terrain("flat", 0.0, 0)
    session.set_controller(options.checkpoint_label(SHIPPED))
    wait_for(lambda: session.worker.call(lambda w: (w.terrain.spec.name, w.main.spec)) == ("flat", str(SHIPPED)),
             timeout=30, what="the shipped policy on flat ground")
    session.set_speed(math.inf)
    page.get_by_role("button", name="Play", exact=True).click()
    wait_for(lambda: session.last_readouts.get("playing"), what="the run to start")
    t0 = time.time()
    last_t, last_body = t0, body_position(session)
    lag_s = []  # how far the look-at point (as the browser reports it) trails the robot, in seconds of its travel
    while time.time() - t0 < 30.0:
        time.sleep(2.0)
        look = np.asarray(session.client.camera.look_at, dtype=float)
        now, body = time.time(), body_position(session)
        speed = float(np.linalg.norm((body - last_body)[:2])) / (now - last_t)  # m/s of wall time
        behind = float(np.linalg.norm((look - body)[:2]))
        lag_s.append(round(behind / max(speed, 0.5), 2))
        last_t, last_body = now, body
    session.sim_button("Pause")
    body = body_position(session)
    assert body[0] > 10.0, body  # it went a long way
    # While it runs the camera keeps up: the report trails the robot by the browser's round trip and a frame or two
    # of software rendering (a few hundred ms on a loaded CPU), never by seconds of travel as a camera that fell
    # further and further behind would.
    assert max(lag_s) < 1.0, lag_s
    time.sleep(1.0)  # the browser reports its camera after the last follow move
    assert in_view(session, body, margin=0.1), (body, session.client.camera.position, session.client.camera.look_at)
    # Look elsewhere with following off, then Reset view brings the robot back into the middle of the view.
    page.get_by_label("Camera follows robot").uncheck()
    wait_for(lambda: not session.follow, what="follow off")
    session.client.camera.position = body + np.array([0.0, 12.0, 3.0])
    session.client.camera.look_at = body + np.array([0.0, 20.0, 0.0])
    wait_for(lambda: not in_view(session, body), what="the robot out of view")
    page.get_by_role("button", name="Reset view").click()
    wait_for(lambda: in_view(session, body, margin=0.25), what="the robot back in view after Reset view")
    assert np.linalg.norm(session.client.camera.look_at - body) < 0.5


def test_ghost_has_its_own_blindfold(tab):
    page, session = tab
    page.get_by_role("tab", name="Run").click()
    page.get_by_label("Show comparison ghost").check()
    wait_for(lambda: session.compare and session.ghost_view.frames, what="comparison ghost")
    page.get_by_label("Blindfold", exact=True).check()
    wait_for(lambda: session.worker.call(lambda w: w.blind), what="blindfold on")
    session.set_speed(4.0)
    page.get_by_role("button", name="Play", exact=True).click()
    # By x ≈ 0.3 m the 1.5 m wide heightmap reaches the first stair (at 1 m): the sighted ghost sees it.
    wait_for(lambda: session.last_readouts.get("ghost_distance", 0) > 0.6, timeout=60, what="the ghost 0.6 m on")
    session.sim_button("Pause")
    main_hm, ghost_hm = session.worker.call(lambda w: (w.main.heightmap.copy(), w.ghost.heightmap.copy()))
    assert np.ptp(main_hm) == 0.0  # the robot is blindfolded: flat
    assert np.ptp(ghost_hm) > 0.05  # the ghost is not: the stairs' first step
    page_shows(page, "sighted: forward")
    page.get_by_label("Blindfold ghost").check()
    wait_for(lambda: np.ptp(session.worker.call(lambda w: w.ghost.heightmap)) == 0.0, what="the ghost blindfolded")
    page_shows(page, "blindfolded: forward")


def test_refused_or_off_grid_height_puts_the_widget_back(tab):
    page, session = tab
    page.get_by_role("tab", name="Run").click()
    box = slider_input(page, session.gui.height)
    for bad in ("25", "7"):
        box.fill(bad)
        box.press("Enter")
        page_shows(page, f"feature height {bad} cm: allowed 0..20 cm in 2 cm steps")
        wait_for(lambda: session.gui.height.value == 10.0, what=f"the height widget back at 10 after {bad}")
        page.wait_for_function("([el, v]) => el.value === v", arg=[box.element_handle(), "10"], timeout=10000)
        assert session.terrain_args[1] == 10.0
        assert session.worker.call(lambda w: w.terrain.height_cm) == 10.0
    box.fill("8")
    box.press("Enter")
    wait_for(lambda: session.worker.call(lambda w: w.terrain.height_cm) == 8.0, what="8 cm accepted")
