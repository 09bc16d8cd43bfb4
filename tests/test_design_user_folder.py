"""The user's designs live in their own folder: saving never touches the shipped ``designs/``, and no saved name
can change what a port string, a group or a shipped design means."""

import json
import shutil
from pathlib import Path

import pytest

from app.state import NeedsConfirmation, check_save_name, save_design
from modbot import paths
from modbot.cli import main
from modbot.design.design import Design, DesignError
from modbot.design.library import available, resolve, user_designs

SHIPPED = Path(__file__).parent.parent / "designs"


def test_saving_goes_to_the_user_folder_only(tmp_path):
    before = {p.name: p.read_bytes() for p in SHIPPED.iterdir()}
    path = save_design(Design.from_string("wwllll"), "my-roller")
    assert path == paths.user_designs_dir() / "my-roller.json"
    assert {p.name: p.read_bytes() for p in SHIPPED.iterdir()} == before
    assert "my-roller" in available() and resolve("my-roller")[0].to_string() == "wwllll"
    with pytest.raises(NeedsConfirmation):  # the user's own design: replaced only once the user confirms
        save_design(Design.from_string("llllll"), "my-roller")
    save_design(Design.from_string("llllll"), "my-roller", overwrite=True)
    assert resolve("my-roller")[0].to_string() == "llllll"


@pytest.mark.parametrize("name, why", [("wnwwnw", "port string"), ("LWLLWL", "port string"),
                                        ("lwllwl", "port string"), ("train", "design group"),
                                        ("test", "design group"), ("groups", "reserved"), ("../x", "safe file name")])
def test_names_that_would_shadow_are_refused(name, why):
    for attempt in (lambda: check_save_name(name),
                    lambda: save_design(Design.from_string("wwwwww"), name, overwrite=True)):
        with pytest.raises(DesignError, match=why):
            attempt()
    assert not list(paths.user_designs_dir().glob("*.json"))


def test_a_shipped_name_cannot_be_saved_over(tmp_path, monkeypatch):
    home = tmp_path / "home"
    shutil.copytree(SHIPPED, home / "designs")
    Design.from_string("llllll", name="spider").save(home / "designs" / "spider.json")
    monkeypatch.setenv("MODBOT_HOME", str(home))
    with pytest.raises(DesignError, match="shipped design"):
        save_design(Design.from_string("wwwwww"), "spider", overwrite=True)
    assert resolve("spider")[0].to_string() == "llllll"


def test_hand_placed_user_files_do_not_shadow(capsys, tmp_path, monkeypatch):
    folder = paths.user_designs_dir()
    folder.mkdir(parents=True)
    (folder / "wnwwnw.json").write_text(json.dumps({"name": "wnwwnw", "ports": "wwwwww"}))
    (folder / "train.json").write_text(json.dumps({"name": "train", "ports": "wwwwww"}))
    assert resolve("wnwwnw")[0].to_string() == "wnwwnw"
    assert [d.to_string() for d in resolve("train")] == ["wllllw", "lwllwl", "llwwll"]
    assert user_designs() == {}
    monkeypatch.chdir(tmp_path)
    assert main(["urdf", "wnwwnw", "-o", str(tmp_path / "x.urdf")]) == 0
    assert "(8 actuated joints)" in capsys.readouterr().out  # four wheels of wnwwnw, not the six of wwwwww
