"""End-to-end: fine-tuning a design from the Train tab with the real trainer (``modbot train``, a tiny budget), the
result picked as the robot's controller against the shipped policy on the ghost, and a protocol run of both. The
README's Train view (docs/screenshots/train.png) is taken here, from this real job."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
import yaml
from conftest import CHROMIUM, free_port

from app import options
from modbot import paths
from test_studio_browser import SCREENSHOTS, page_shows, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.slow]
SHIPPED = paths.shipped_policy()  # the finetune preset starts from it, and the ghost runs it zero-shot
DESIGN = "wlllwl"  # a test design: the shipped policy never trained on it
# The finetune preset's recipe with a budget of seconds (iterations come from the Train tab's field). The studio
# reads it as its finetune preset, so the Train tab shows the budget the job really runs, and config.yaml has it.
TINY = {"eval_episodes": 1, "eval_steps": 24, "workers": 1, "select_episodes": 1,
        "imitation": {"gaits": ["tripod", "tripod:lift=0.1"], "search_episodes": 1, "heights_cm": [2.0],
                      "episodes": 1, "steps": 24, "clone": {"steps": 2, "batch": 2, "window": 8}}}


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    if not os.path.exists(CHROMIUM):
        pytest.skip(f"{CHROMIUM} is absent")
    from app.jobs import trainer_command
    from app.server import Studio, StudioConfig

    real = options.finetune_preset

    def tiny_preset() -> dict:
        preset = real()
        for key, value in TINY.items():
            preset[key] = {**preset.get(key, {}), **value} if isinstance(value, dict) else value
        return preset

    patch = pytest.MonkeyPatch()
    patch.setattr(options, "finetune_preset", tiny_preset)
    st = Studio(StudioConfig(port=free_port(), lite=True, checkpoint="tripod", design=DESIGN, terrain="stairs",
                             height_cm=10.0, max_sessions=1, runs_dir=str(tmp_path_factory.mktemp("runs"))),
                job_command=trainer_command)  # the real trainer: python -m modbot.cli train --config ...
    yield st
    st.stop()
    patch.undo()


def number_input(page, handle):
    """The input box of a viser number field (found through its label, whose ``for`` is the field's uuid)."""
    return page.locator(f"xpath=//label[@for='{handle._impl.uuid}']/ancestor::div[.//input][1]"
                        "//input[not(@type='hidden')]").last


def test_finetune_this_design_with_the_real_trainer_then_compare_by_a_protocol_run(tab, studio):
    page, session = tab
    assert session.onscreen == DESIGN
    page.get_by_role("tab", name="Train").click()
    page_shows(page, f"trains on {DESIGN}")  # the editor's design, shown before starting
    page_shows(page, "imitates the baseline gait tuned to the design (first a search over 2 gaits")
    box = number_input(page, session.gui.finetune_iters)
    box.fill("2")
    box.press("Enter")
    wait_for(lambda: session.gui.finetune_iters.value == 2, what="2 iterations on the server")
    page_shows(page, "Budget: 2 iterations; each: 1 demonstration episodes per height (2 cm), 2 cloning steps")
    t0 = time.time()
    page.get_by_role("button", name="Fine-tune the shipped policy on this design").click()
    # (the Train tab's intro says "running" too: wait for the job itself, then for its status line)
    wait_for(lambda: studio.jobs.poll() is not None, timeout=60, what="the fine-tune job to start")
    job = studio.jobs.poll()
    page_shows(page, job.name)
    config = yaml.safe_load((Path(job.run_dir) / "config.yaml").read_text())
    assert config["designs"] == [DESIGN] and config["terrains"] == ["stairs"] and config["iterations"] == 2
    assert config["init_checkpoint"] == str(SHIPPED.resolve())
    assert config["imitation"]["enabled"] and config["imitation"]["clone"]["steps"] == 2
    # Live progress: the bar and the status line follow the trainer's progress file.
    wait_for(lambda: studio.jobs.poll().state != "running" or studio.jobs.poll().iteration >= 1, timeout=600,
             what="the first iteration")
    wait_for(lambda: studio.jobs.poll().state != "running", timeout=600, what="the job to end")
    job = studio.jobs.poll()
    assert job.state == "done", studio.jobs.log_tail(job, 2000)
    assert len(job.history) == 2 and all("eval_distance" in h for h in job.history), job.history
    page_shows(page, "is in the controller list", timeout=30000)
    wait_for(lambda: session.gui.train_plot.visible and len(session.gui.train_plot.data[0]) == 2,
             what="the training curve with both iterations")
    page.get_by_text("Training curve").evaluate("el => el.scrollIntoView({block: 'center'})")
    time.sleep(1.0)  # the browser draws the curve
    page.screenshot(path=str(SCREENSHOTS / "train.png"))
    print(f"fine-tune job in the studio: {time.time() - t0:.0f} s")
    # The result drives the robot, the shipped policy the ghost.
    page.get_by_role("button", name="Compare the result with the shipped policy").click()
    wait_for(lambda: session.worker.call(lambda w: (w.main.spec, w.ghost is not None and w.ghost.spec))
             == (str(job.checkpoint), str(SHIPPED)), timeout=60, what="fine-tuned robot and shipped ghost")
    assert options.controller_label(str(job.checkpoint)).endswith("policy.pt")
    page.get_by_role("tab", name="Run").click()
    session.set_speed(float("inf"))
    page.get_by_role("button", name="Protocol run (200 steps)").click()
    wait_for(lambda: session.worker.call(lambda w: w.protocol is not None and w.protocol.finished), timeout=180,
             what="the protocol run to end")
    p = session.worker.call(lambda w: w.protocol)
    assert {slot: t.controller for slot, t in p.tracks.items()} == {"main": str(job.checkpoint),
                                                                    "ghost": str(SHIPPED)}
    assert all(t.steps == 200 or t.flipped for t in p.tracks.values())
    page_shows(page, "Same figures as")
    page_shows(page, f"{p.tracks['main'].distance:.2f} m")
    page_shows(page, f"{p.tracks['ghost'].distance:.2f} m")
