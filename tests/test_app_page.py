"""The page script's reports, link parameters, the studio's height grid, design lists and controller labels."""

import json

import numpy as np

import pytest

from app import options
from app.page import MIN_FPS, link_parameters, page_script, parse_report, pixel_ratio_script
from app.scene import HEIGHT_BAND_M, heightmap_colours


def test_reports_and_the_render_decision():
    r = parse_report(json.dumps({"renderer": "ANGLE (Google, Vulkan 1.3.0 (SwiftShader Device (Subzero)))",
                                 "fps": None, "phase": "initial", "query": "?design=lwllwl"}))
    assert r.software and not r.slow and r.query == "?design=lwllwl" and "software WebGL" in r.reason()
    gpu = parse_report(json.dumps({"renderer": "ANGLE (NVIDIA GeForce RTX 3060)", "fps": MIN_FPS - 1,
                                   "phase": "fps"}))
    assert not gpu.software and gpu.slow and "frames per second" in gpu.reason()
    assert not parse_report(json.dumps({"renderer": "Apple M2", "fps": 60.0, "phase": "fps"})).slow
    assert parse_report(json.dumps({"key": "space"})).key == "space"
    assert parse_report(json.dumps({"port": 3})).port == 3
    for junk in ("", "typed by hand", "[1, 2]", json.dumps({"port": 9})):
        assert parse_report(junk) is None


def test_link_parameters_refuse_unknown_keys():
    assert link_parameters("?design=lwllwl&terrain=curbs&height=6") == {"design": "lwllwl", "terrain": "curbs",
                                                                        "height": "6"}
    assert link_parameters("") == {}
    with pytest.raises(ValueError, match="link parameter 'hieght': unknown; allowed: design, terrain"):
        link_parameters("?hieght=6")


def test_the_script_reports_into_its_field_and_lists_the_keys():
    js = page_script("abc-123", measure_fps=True, shortcuts=True)
    assert 'label[for="\' + fieldId + \'"]' in js and '"abc-123"' in js and '["space", "r", "z", "y"]' in js
    assert "[]" in page_script("abc-123", measure_fps=True, shortcuts=False, phase="recheck")


def test_the_pixel_ratio_script_sets_viewers_ratio_and_leaves_the_users_alone():
    assert "fixedDpr: 0.5" in pixel_ratio_script(0.5) and "fixedDpr: null" in pixel_ratio_script(None)
    assert 'has("fixedDpr")' in pixel_ratio_script(0.5)  # a ratio in the page's address wins


def test_heightmap_colours_step_in_bands_and_grey_when_blind():
    heights = np.array([0.0, 0.2 * HEIGHT_BAND_M, 0.4 * HEIGHT_BAND_M, HEIGHT_BAND_M, 0.5])
    c = heightmap_colours(heights, blind=False)
    assert c.dtype == np.uint8 and c.shape == (5, 3)
    assert (c[0] == c[1]).all() and (c[1] == c[2]).all()  # within a band: unchanged, so not sent again
    assert not (c[2] == c[3]).all() and c[3, 0] > c[0, 0] and c[3, 2] < c[0, 2]  # higher: redder, less blue
    assert (c[4] == [255, 120, 0]).all()  # from 40 cm up: red
    assert (heightmap_colours(heights, blind=True) == 120).all()


@pytest.mark.parametrize("value,ok", [(0, True), (10, True), ("8", True), (20.0, True), (7, False), (25, False),
                                      (-2, False), (10.5, False), ("x", False)])
def test_heights_on_the_sliders_grid_only(value, ok):
    if ok:
        assert options.check_height_cm(value) == float(value)
    else:
        with pytest.raises(ValueError, match="allowed 0..20 cm in 2 cm steps"):
            options.check_height_cm(value)


def test_design_lists_keep_shipped_and_saved_designs_apart():
    from modbot import paths
    from modbot.design.design import Design

    Design.from_string("wnllnw").save(paths.user_designs_dir() / "my-bot.json")  # this test's own user folder
    entries = options.design_entries()
    shipped = [e for e in entries if e.shipped]
    assert [e.name for e in entries if not e.shipped] == ["my-bot"]
    assert [e.name for e in shipped[:3]] == ["wllllw", "lwllwl", "llwwll"]  # the train group first
    lw = next(e for e in shipped if e.name == "lwllwl")
    assert lw.label.startswith("lwllwl (train") and "paper training design" in lw.describe()  # (train, wide)
    assert next(e for e in entries if e.name == "my-bot").label == "my-bot (wnllnw)"


def test_controller_labels_are_short():
    from modbot import paths

    assert options.controller_label("tripod") == "tripod"
    assert options.controller_label(str(paths.checkpoints_dir() / "modbot-paper.pt")) == \
        "checkpoints/modbot-paper.pt"
    assert options.controller_label("/tmp/some/where/run7/policy.pt") == "run7/policy.pt"


def test_the_studio_starts_with_the_shipped_policy_whatever_the_file_times(tmp_path, monkeypatch):
    import os
    import shutil

    from modbot import paths

    (tmp_path / "checkpoints").mkdir()
    for name in (paths.SHIPPED_POLICY, paths.PAPER_POLICY):
        shutil.copyfile(paths.checkpoints_dir() / paths.PAPER_POLICY, tmp_path / "checkpoints" / name)
    os.utime(tmp_path / "checkpoints" / paths.SHIPPED_POLICY, (1, 1))  # the older of the two
    monkeypatch.setenv("MODBOT_HOME", str(tmp_path))
    assert options.default_controller() == str(tmp_path / "checkpoints" / "modbot-wide.pt")
    (tmp_path / "checkpoints" / paths.SHIPPED_POLICY).unlink()
    assert options.default_controller().endswith("modbot-paper.pt")  # else the newest


def test_the_heightmap_view_sends_its_colours_only_when_they_change():
    from app.scene import HeightmapView

    class Cloud:
        def __init__(self):
            self.sent = []

        def __setattr__(self, key, value):
            if key == "colors":
                self.sent.append(value)
            object.__setattr__(self, key, value)

    class Scene:
        def add_point_cloud(self, name, points, colours, **kwargs):
            self.cloud = Cloud()
            return self.cloud

    scene = Scene()
    view = HeightmapView(scene)
    state = np.zeros(6)
    state[2] = 0.3
    flat = np.full(441, -0.3)  # the ground under every point
    view.update(state, flat, blind=False)
    state[0] = 0.05  # a step on: the points move, the colours stay
    view.update(state, flat + 0.01, blind=False)
    assert scene.cloud.sent == []
    view.update(state, flat + 0.1, blind=False)  # a stair under every point: new colours
    view.update(state, flat + 0.1, blind=True)  # blindfolded: grey
    assert len(scene.cloud.sent) == 2 and (scene.cloud.sent[-1] == 120).all()


def test_modbot_eval_defaults_to_the_shipped_policy_else_the_tripod(tmp_path, monkeypatch):
    import shutil

    from modbot import paths

    (tmp_path / "checkpoints").mkdir()
    monkeypatch.setenv("MODBOT_HOME", str(tmp_path))
    assert paths.default_policy_spec() == "tripod"  # an install without the checkpoints folder's files
    shipped = tmp_path / "checkpoints" / "modbot-wide.pt"
    shutil.copyfile(paths.PACKAGE_ROOT / "checkpoints" / paths.PAPER_POLICY, shipped)
    assert paths.default_policy_spec() == str(shipped)
