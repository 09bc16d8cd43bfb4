"""Fixtures for the studio's end-to-end tests: an in-process studio (lite render) and headless Chromium.

Chromium comes from Debian (``apt-get install -y chromium chromium-driver``); Playwright's own browser download
is not used. The tests skip, saying why, only when ``/usr/bin/chromium`` is absent.
"""

from __future__ import annotations

import os
import socket
import time

import pytest

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-unsafe-swiftshader"]
VIEWPORT = {"width": 1400, "height": 900}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


FAKE_TRAINER = r'''
import json, sys, time, pathlib
args = sys.argv[1:]
run = pathlib.Path(args[args.index("--run-dir") + 1])
n = 4
for i in range(1, n + 1):
    hist = [{"iteration": k, "eval_distance": 0.3 * k, "imagined_reward": -1 + 0.2 * k} for k in range(1, i + 1)]
    (run / "p.tmp").write_text(json.dumps({"iteration": i, "iterations": n, "phase": "policy", "eta_s": n - i,
                                           "history": hist}))
    (run / "p.tmp").replace(run / "progress.json")
    time.sleep(1.5)
# It ends only once the test creates RUN/finish (or after two minutes): on a loaded machine the browser may take
# longer than any fixed run time to show that the job runs, and the test checks what a running job refuses.
deadline = time.time() + 120
while not (run / "finish").exists() and time.time() < deadline:
    time.sleep(0.1)
(run / "policy.pt").write_bytes(b"not a real checkpoint")
'''


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    if not os.path.exists(CHROMIUM):
        pytest.skip(f"{CHROMIUM} is absent: install it with `apt-get update && apt-get install -y chromium "
                    "chromium-driver` to run the browser tests")
    import sys

    from app.server import Studio, StudioConfig

    script = tmp_path_factory.mktemp("trainer") / "fake_trainer.py"
    script.write_text(FAKE_TRAINER)
    st = Studio(StudioConfig(port=free_port(), lite=True, checkpoint="tripod", design="llllll",
                             terrain="stairs", height_cm=10.0, max_sessions=2,
                             runs_dir=str(tmp_path_factory.mktemp("runs"))),
                job_command=lambda cfg, run: [sys.executable, str(script), "--config", str(cfg), "--run-dir", str(run)])
    yield st
    st.stop()


@pytest.fixture(scope="module")
def browser(studio):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield b
        b.close()


def studio_state(studio, page=None) -> str:
    """What the studio and the page were doing, for a failure message: the sessions (design on screen, whether
    the simulation thread is up and ready), the queue, and the end of the page's text."""
    sessions = [f"{s.onscreen or '(nothing on screen)'}, thread {'alive' if s.worker.is_alive() else 'ended'}, "
                f"{'ready' if s.worker.ready.is_set() else 'building'}" for s in studio.session_list()]
    with studio._lock:
        waiting = len(studio._waiting)
    text = "" if page is None else page_text(page)
    return f"sessions {sessions}, {waiting} queued; page text: {text!r}"


def page_text(page, tail: int = 300) -> str:
    """The end of the page's text on one line, for a failure message (a crashed or closed page says so)."""
    try:
        return page.evaluate("document.body.innerText")[-tail:].replace("\n", " | ")
    except Exception as err:
        return f"(page unreadable: {type(err).__name__})"


@pytest.fixture()
def tab(studio, browser):
    """(page, session): a fresh browser tab and its server-side session, robot on screen."""
    before = {id(s) for s in studio.session_list()}
    page = browser.new_page(viewport=VIEWPORT)
    page.goto(studio.url)
    deadline = time.time() + 120  # a loaded 2-core machine: software WebGL beside the simulations
    session = None
    while time.time() < deadline and session is None:
        new = [s for s in studio.session_list() if id(s) not in before]
        if new and new[0].onscreen:
            session = new[0]
        time.sleep(0.05)
    assert session is not None, f"the browser tab never got a session: {studio_state(studio, page)}"
    try:
        page.wait_for_function("document.body.innerText.includes('Robot on screen')", timeout=120000)
    except Exception as err:
        raise AssertionError(f"the tab never showed 'Robot on screen': {studio_state(studio, page)}") from err
    yield page, session
    page.close()

