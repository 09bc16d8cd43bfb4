"""End-to-end: what the page script does (app.page) — the render chosen from the browser's report, link
parameters, keyboard shortcuts, clickable diagram ports — and the protocol run's summary and plot. This studio
is started without ``--lite``, as a user would start it."""

from __future__ import annotations

import math
import sys
import time

import pytest
from conftest import CHROMIUM, free_port

from test_studio_browser import page_shows, wait_for

from app.page import LITE_PIXEL_RATIO
from app.session import HEIGHTMAP_HZ_FULL, HEIGHTMAP_HZ_LITE

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    import os

    if not os.path.exists(CHROMIUM):
        pytest.skip(f"{CHROMIUM} is absent")
    from app.server import Studio, StudioConfig

    st = Studio(StudioConfig(port=free_port(), checkpoint="tripod", design="llllll", terrain="stairs",
                             height_cm=10.0, max_sessions=2, runs_dir=str(tmp_path_factory.mktemp("runs"))),
                job_command=lambda cfg, run: [sys.executable, "-c", "pass"])
    yield st
    st.stop()


def test_software_webgl_keeps_the_light_render_and_says_so(tab):
    page, session = tab
    wait_for(lambda: session.browser is not None and session.browser.renderer != "", timeout=30,
             what="the page's renderer report")
    assert session.browser.software, session.browser  # headless Chromium draws with SwiftShader
    page_shows(page, "software WebGL")
    assert session.lite and session.gui.lite.value
    wait_for(lambda: "software" in session.gui.browser_txt.value, what="the Browser field's summary")
    nodes = session.client.scene._handle_from_node_name
    wait_for(lambda: "/terrain/ground" in nodes, what="the terrain drawn")
    assert "/terrain/grid" not in nodes  # the light render goes without the ground grid
    wait_for(lambda: session.robot_view._meshes, what="the robot drawn")

    def materials() -> set[str]:
        return {m.material for m in session.robot_view._meshes} | {nodes["/terrain/ground"].material}

    assert materials() == {"toon3"}  # and with the cheaper material
    assert session.heightmap_hz == HEIGHTMAP_HZ_LITE
    # The light render starts without the heightmap points (the user can show them).
    assert not session.show_heightmap and not session.gui.show_hm.value

    def pixels_per_css_pixel() -> float:  # the 3D view's canvas (the widest one; the 2D overlay has no pixels)
        return page.evaluate("Math.max(...Array.from(document.querySelectorAll('canvas'))"
                             ".map(c => c.width / Math.max(1, c.clientWidth)))")

    wait_for(lambda: abs(pixels_per_css_pixel() - LITE_PIXEL_RATIO) < 0.01, what="the view at half resolution")
    # The user may still ask for the full render; the choice sticks.
    page.get_by_label("Light render").uncheck()
    wait_for(lambda: not session.lite, what="full render on request")
    wait_for(lambda: "/terrain/grid" in nodes, what="the ground grid with the full render")
    wait_for(lambda: materials() == {"standard"}, what="the standard material with the full render")
    wait_for(lambda: pixels_per_css_pixel() > 0.7, what="the full render's own resolution")
    assert session.heightmap_hz == HEIGHTMAP_HZ_FULL
    wait_for(lambda: session.show_heightmap and session.gui.show_hm.value, what="the points with the full render")
    # Once the user has set the points, a change of render leaves them as set.
    page.get_by_role("tab", name="Run").click()
    page.get_by_label("Show heightmap points").uncheck()
    wait_for(lambda: not session.show_heightmap, what="the points hidden on request")
    page.get_by_label("Light render").check()
    wait_for(lambda: session.lite, what="the light render again")
    page.get_by_label("Light render").uncheck()
    wait_for(lambda: not session.lite, what="the full render again")
    assert not session.show_heightmap and not session.gui.show_hm.value


def test_link_opens_a_design_on_a_terrain_and_a_bad_link_says_why(tab, studio):
    page, session = tab
    page.goto(studio.url + "/?design=lwllwl&terrain=curbs&height=6")
    wait_for(lambda: any(s.onscreen == "lwllwl" for s in studio.session_list()), timeout=60,
             what="the linked design on screen")
    linked = next(s for s in studio.session_list() if s.onscreen == "lwllwl")
    wait_for(lambda: linked.worker.call(lambda w: (w.terrain.spec.name, w.terrain.height_cm)) == ("curbs", 6.0),
             what="the linked terrain")
    assert linked.gui.terrain.value == "curbs" and linked.gui.height.value == 6.0
    page.goto(studio.url + "/?height=7")
    page_shows(page, "Link: not done", timeout=60000)
    page_shows(page, "feature height 7 cm")


def test_keyboard_shortcuts_and_clickable_diagram_ports(tab):
    page, session = tab
    page.get_by_role("button", name="Wheel", exact=True).click()
    wait_for(lambda: session.module == "wheel", what="module selection")
    page.locator('[data-modbot-port="2"]').first.click()
    wait_for(lambda: session.onscreen == "lwllll", what="a wheel on port 2 from the diagram")
    page.evaluate("document.activeElement && document.activeElement.blur()")  # keys outside any text box
    # The page types its reports into one field that the server writes its summary back into, and a report typed
    # just as that write-back lands is lost (a known race of this channel): a press is repeated once if its
    # effect has not shown within 5 s, so that the test checks what each key does, not that race.

    def press(key, done, what):
        page.keyboard.press(key)
        try:
            wait_for(done, timeout=5.0, what=what)
        except AssertionError:
            page.keyboard.press(key)
            wait_for(done, what=what)

    press("z", lambda: session.onscreen == "llllll", "z: undo")
    press("y", lambda: session.onscreen == "lwllll", "y: redo")
    press("Space", lambda: session.worker.call(lambda w: w.playing), "space: play")
    assert session.markers.frame.visible is False  # the port markers are hidden while it runs
    press("Space", lambda: not session.worker.call(lambda w: w.playing), "space: pause")
    assert session.markers.frame.visible is True
    press("r", lambda: session.worker.call(lambda w: w.t) == 0.0, "r: reset")
    page.get_by_text("Help").first.click()
    page_shows(page, "Space")


def test_protocol_run_shows_a_summary_and_a_distance_plot(tab):
    page, session = tab
    page.get_by_role("tab", name="Run").click()
    page.get_by_label("Show comparison ghost").check()
    wait_for(lambda: session.compare and session.ghost_view.frames, what="comparison ghost")
    session.set_speed(math.inf)
    page.get_by_role("button", name="Protocol run (200 steps)").click()
    wait_for(lambda: session.worker.call(lambda w: w.protocol is not None and w.protocol.finished), timeout=120,
             what="the protocol run to end")
    page_shows(page, "Same figures as")
    p = session.worker.call(lambda w: w.protocol)
    assert set(p.tracks) == {"main", "ghost"}
    page_shows(page, f"{p.tracks['main'].distance:.2f} m")
    assert session.gui.protocol_plot.visible
    x, main, ghost = session.gui.protocol_plot.data
    assert len(x) == 201 and main[-1] == pytest.approx(p.tracks["main"].distance)
    time.sleep(0.5)
