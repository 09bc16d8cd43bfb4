"""End-to-end: the studio in headless Chromium, driven by Playwright like a user (3D clicks aimed by projecting
world points through the tab's camera). Screenshots of the Design and Run views are taken on every run (the Train
view in test_studio_finetune.py, from a real job); they replace the README's pictures in docs/screenshots/ only
when MODBOT_SCREENSHOTS=1, so a test run leaves the tree clean."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import pytest
from conftest import page_text

from app import options
from app.projection import project_for_camera

REFRESH_SCREENSHOTS = os.environ.get("MODBOT_SCREENSHOTS") == "1"
SCREENSHOTS = (Path(__file__).resolve().parents[2] / "docs" / "screenshots" if REFRESH_SCREENSHOTS
               else Path(tempfile.mkdtemp(prefix="modbot-screenshots-")))

pytestmark = pytest.mark.browser
# A page load on a loaded 2-core machine (software WebGL beside the simulations) can take a minute and more.
LOADED_PAGE_MS = 120000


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
    from playwright.sync_api import TimeoutError as PageTimeout

    try:
        page.wait_for_function("t => document.body.innerText.includes(t)", arg=text, timeout=timeout)
    except PageTimeout:
        raise AssertionError(f"the page never showed {text!r} in {timeout / 1000:g} s; it shows: "
                             f"{page_text(page)!r}") from None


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
    # For the screenshot: hide the heightmap points (Run tab), come back to the Design tab.
    page.get_by_role("tab", name="Run").click()
    page.get_by_label("Show heightmap points").uncheck()
    wait_for(lambda: not session.show_heightmap, what="heightmap hidden")
    page.get_by_role("tab", name="Design").click()
    time.sleep(0.5)
    page.screenshot(path=str(SCREENSHOTS / "design.png"))


def test_load_shipped_design(tab):
    page, session = tab
    page.get_by_label("Shipped design").click()
    page.get_by_role("option", name="wlllwl (test, fourleg-unseen)", exact=True).click()
    page_shows(page, "Four legs")  # the selected design's description
    page.get_by_role("button", name="Load design").click()
    wait_for(lambda: session.onscreen == "wlllwl", what="loaded design on screen")
    page_shows(page, "Robot on screen: wlllwl")
    wait_for(lambda: "port1_wheel_drive" in session.gui.urdf_text, what="the URDF panel to follow")
    with page.expect_download() as download:
        page.get_by_role("button", name="Download URDF").click()
    assert download.value.suggested_filename == "wlllwl.urdf"
    text = open(download.value.path()).read()
    assert 'robot name="modbot_wlllwl"' in text and "port5_wheel_steer" in text
    assert text.count("\n") > 100  # indented, one element per line


def test_run_moves_forward(tab):
    page, session = tab
    page.get_by_role("tab", name="Run").click()
    page.get_by_label("Show comparison ghost").check()
    wait_for(lambda: session.compare and session.ghost_view.frames, what="comparison ghost")
    page.get_by_role("button", name="Play", exact=True).click()
    wait_for(lambda: session.last_readouts.get("time", 0) > 3.0, timeout=20, what="3 simulated seconds")
    # no_wait_after: a busy page (software WebGL drawing the run) need not settle before the click counts.
    page.get_by_role("button", name="Pause", exact=True).click(no_wait_after=True)
    wait_for(lambda: not session.worker.call(lambda w: w.playing), what="paused")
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


def test_train_job_progress_survives_reload_and_checkpoint_is_listed(tab, studio):
    page, session = tab
    import yaml
    from playwright.sync_api import expect

    page.get_by_role("tab", name="Train").click()
    page_shows(page, f"Budget: {options.finetune_preset()['iterations']} iterations")  # the preset's own
    if studio.jobs.poll() is None:
        expect(page.get_by_role("button", name="Cancel training")).to_be_disabled()  # no job: nothing to cancel
    finetune = page.get_by_role("button", name="Fine-tune the shipped policy on this design")
    finetune.click()
    # (the Train tab's intro says "running" too: wait for the job itself, then for its status line)
    wait_for(lambda: studio.jobs.poll() is not None, timeout=60, what="the fine-tune job to start")
    job = studio.jobs.poll()
    page_shows(page, job.name)
    assert job.state == "running" and job.name.startswith("finetune-llllll")
    config = yaml.safe_load((Path(job.run_dir) / "config.yaml").read_text())
    assert config["designs"] == ["llllll"] and config["terrains"] == ["stairs"]
    assert Path(config["init_checkpoint"]).is_absolute() and config["init_checkpoint"].endswith("modbot-wide.pt")
    expect(page.get_by_role("button", name="Cancel training")).to_be_enabled()
    finetune.click()  # one job at a time
    page_shows(page, "already running")
    # A reload is a new tab and session: the job is still there.
    page.reload()
    wait_for(lambda: any(s.onscreen and s is not session for s in studio.session_list()), timeout=60,
             what="the reloaded tab's session")
    page.get_by_role("tab", name="Train").click()
    page_shows(page, job.name)
    assert studio.jobs.poll().state == "running"  # the fake trainer waits for its finish file
    (Path(job.run_dir) / "finish").touch()
    wait_for(lambda: studio.jobs.poll().state == "done", timeout=30, what="the job to finish")
    page_shows(page, "is in the controller list")
    new = [s for s in studio.session_list() if s is not session][-1]
    labels = list(new.controller_options())
    assert any(label.endswith("policy.pt") for label in labels), labels
    # The fake trainer's checkpoint cannot control anything: a notification, the tripod keeps going.
    label = next(label for label in labels if label.endswith("policy.pt"))
    new.set_controller(label)
    page_shows(page, "Controller unavailable")
    assert new.worker.call(lambda w: w.main.spec) == "tripod" and new.onscreen == "llllll"


def test_session_limit_queue_and_close_on_disconnect(tab, studio, browser):
    page, session = tab
    assert studio.limit.max_sessions == 2
    second = browser.new_page(viewport={"width": 900, "height": 600})
    third = browser.new_page(viewport={"width": 900, "height": 600})
    try:  # (closed in any case: a tab left open would hold a slot of the next test's studio)
        second.goto(studio.url)
        page_shows(second, "Robot on screen", timeout=LOADED_PAGE_MS)
        third.goto(studio.url)
        page_shows(third, "The studio is full", timeout=LOADED_PAGE_MS)
        assert len(studio.session_list()) == 2
        workers = [s.worker for s in studio.session_list() if s is not session]
        second.close()  # its simulation closes, and the waiting tab gets the slot
        wait_for(lambda: not workers[0].is_alive(), what="the closed tab's simulation thread to end")
        page_shows(third, "Robot on screen", timeout=LOADED_PAGE_MS)
        assert len(studio.session_list()) == 2
        third.close()
        wait_for(lambda: len(studio.session_list()) == 1, what="the third tab's session to close")
    finally:
        for extra in (second, third):
            if not extra.is_closed():
                extra.close()


def test_save_checks_names_and_confirms_overwrite(tab, tmp_path, monkeypatch):
    from modbot import paths
    from modbot.design.design import Design

    page, session = tab
    shipped = {p.name: p.read_bytes() for p in paths.designs_dir().iterdir()}
    mine = paths.user_designs_dir()  # the test's own user folder (tests/conftest.py)
    fill_text(page, session.gui.name_txt, "Name", "../escape")
    page.get_by_role("button", name="Save design").click()
    page_shows(page, "not a safe file name")
    fill_text(page, session.gui.ports_txt, "Port string", "wnllnw")
    page.get_by_role("button", name="Apply port string").click()
    wait_for(lambda: session.onscreen == "wnllnw", what="typed design on screen")
    fill_text(page, session.gui.name_txt, "Name", "lwllwl")  # a shipped design and a port string: refused
    page.get_by_role("button", name="Save design").click()
    page_shows(page, "is a port string")
    assert {p.name: p.read_bytes() for p in paths.designs_dir().iterdir()} == shipped
    fill_text(page, session.gui.name_txt, "Name", "my-bot")
    page.get_by_role("button", name="Save design").click()
    wait_for(lambda: (mine / "my-bot.json").exists(), what="the new design file")
    fill_text(page, session.gui.ports_txt, "Port string", "llllll")
    page.get_by_role("button", name="Apply port string").click()
    wait_for(lambda: session.onscreen == "llllll", what="the hexapod on screen")
    page.get_by_role("button", name="Save design").click()  # the user's own design: asks first
    page_shows(page, "Overwrite design 'my-bot'?")
    assert Design.load(mine / "my-bot.json").to_string() == "wnllnw"
    page.get_by_role("button", name="Overwrite").click()
    # The first save's "Design saved" may still be on the page, so wait for the file itself.
    wait_for(lambda: Design.load(mine / "my-bot.json").to_string() == "llllll", what="the overwritten design")
    page_shows(page, "llllll → ")
    # Saved designs are listed apart from the shipped ones.
    wait_for(lambda: "my-bot (llllll)" in session.gui.user_dd.options, what="the saved design in 'Your designs'")
    assert not any(o.startswith("my-bot") for o in session.gui.design_dd.options)
