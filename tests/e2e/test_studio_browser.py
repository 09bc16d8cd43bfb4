"""End-to-end: the studio in headless Chromium, driven by Playwright like a user (3D clicks aimed by projecting
world points through the tab's camera). Screenshots of the Design and Run views go to docs/screenshots/."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from app.projection import project_for_camera

SCREENSHOTS = Path(__file__).resolve().parents[2] / "docs" / "screenshots"

pytestmark = pytest.mark.browser


def click_world(page, session, point) -> None:
    cam = session.client.camera
    uv = project_for_camera(point, cam)
    assert uv is not None, f"{point} is behind the camera"
    box = page.locator("canvas").first.bounding_box()
    page.mouse.click(box["x"] + uv[0] * box["width"] / cam.image_width,
                     box["y"] + uv[1] * box["height"] / cam.image_height)


def wait_for(pred, timeout=15.0, what="condition"):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if pred():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def fill_text(page, handle, label: str, text: str) -> None:
    """Type into a viser text input (found by its label) and wait until the server has the value."""
    field = page.locator(f"xpath=//label[normalize-space()='{label}']/ancestor::div[.//input][1]//input").first
    field.fill(text)
    wait_for(lambda: handle.value == text, what=f"{label} = {text!r} on the server")


def page_shows(page, text: str, timeout: float = 15000) -> None:
    page.wait_for_function("t => document.body.innerText.includes(t)", arg=text, timeout=timeout)


def test_click_port_attaches_wheel(tab):
    page, session = tab
    assert session.onscreen == "llllll"
    page.get_by_role("button", name="Wheel", exact=True).click()
    wait_for(lambda: session.module == "wheel", what="module selection")
    click_world(page, session, session.port_marker_world(2))
    wait_for(lambda: session.onscreen == "lwllll", what="robot rebuilt with a wheel on port 2")
    page_shows(page, "Robot on screen: lwllll")
    assert session.editor.design.to_string() == "lwllll"
    # Mirror mode: port 1 (front left) and its twin, port 6 (front right), change together.
    page.get_by_label("Mirror mode").check()
    wait_for(lambda: session.editor.mirror, what="mirror mode")
    click_world(page, session, session.port_marker_world(1))
    wait_for(lambda: session.onscreen == "wwlllw", what="mirrored edit")
    page.get_by_role("button", name="Undo").click()
    wait_for(lambda: session.onscreen == "lwllll", what="undo")
    page.get_by_role("button", name="Redo").click()
    wait_for(lambda: session.onscreen == "wwlllw", what="redo")
    page_shows(page, "Robot on screen: wwlllw")
    time.sleep(0.3)
    page.screenshot(path=str(SCREENSHOTS / "design.png"))


def test_load_shipped_design(tab):
    page, session = tab
    page.get_by_label("Shipped design").click()
    page.get_by_role("option", name="wlllwl", exact=True).click()
    page.get_by_role("button", name="Load design").click()
    wait_for(lambda: session.onscreen == "wlllwl", what="loaded design on screen")
    page_shows(page, "Robot on screen: wlllwl")


def test_run_moves_forward(tab):
    page, session = tab
    page.get_by_role("tab", name="Run").click()
    page.get_by_label("Show comparison ghost").check()
    wait_for(lambda: session.compare and session.ghost_view.frames, what="comparison ghost")
    page.get_by_role("button", name="Play", exact=True).click()
    wait_for(lambda: session.last_readouts.get("time", 0) > 3.0, timeout=20, what="3 simulated seconds")
    page.get_by_role("button", name="Pause", exact=True).click()
    r = session.last_readouts
    assert r["distance"] > 0.3, r  # the tripod walks ~0.2 m/s
    assert not r["flipped"] and "ghost_distance" in r
    page_shows(page, "forward")
    text = page.inner_text("body")
    assert "forward 0.00 m" not in text
    time.sleep(0.3)
    page.screenshot(path=str(SCREENSHOTS / "run.png"))


def test_invalid_action_notifies_and_app_still_answers(tab):
    page, session = tab
    fill_text(page, session.gui.ports_txt, "Port string", "lwxq")
    page.get_by_role("button", name="Apply port string").click()
    page_shows(page, "Port string: not done")
    page_shows(page, "expected 6 letters")
    assert session.onscreen == "llllll"
    # No limbs at all: a validation message, and the last valid design stays on screen and runnable.
    fill_text(page, session.gui.ports_txt, "Port string", "nnnnnn")
    page.get_by_role("button", name="Apply port string").click()
    page_shows(page, "invalid")
    assert session.editor.error and session.onscreen == "llllll"
    # A checkpoint that cannot be loaded: a notification, the tripod keeps the robot going.
    session.worker.submit("controller", "/nonexistent/policy.pt")
    page_shows(page, "Controller unavailable")
    page.get_by_role("tab", name="Run").click()
    page.get_by_role("button", name="Step", exact=True).click()
    wait_for(lambda: session.last_readouts.get("time", 0) > 0.05, what="a single step")
    assert session.last_readouts["controller"] == "tripod"
