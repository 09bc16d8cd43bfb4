"""The studio's design-editing state without a browser: edits, mirror mode, undo/redo, validation, saving."""

import pytest

from app.state import DesignEditor, NeedsConfirmation, check_save_name, mirror_port, save_design
from modbot.design.design import Design, DesignError


def editor(text="llllll"):
    return DesignEditor(Design.from_string(text))


def test_port_click_edits_draft_and_design():
    ed = editor()
    assert ed.set_port(2, "wheel")
    assert ed.draft_string == "lwllll" and ed.design.to_string() == "lwllll" and ed.valid
    assert not ed.set_port(2, "wheel")  # same module again: no change, no history entry
    assert ed.set_port(2, "empty") and ed.draft_string == "lnllll"
    assert [n.label for n in ed.design.nodes][:2] == ["body", "port1_leg"]
    assert len(ed.design.edges) == 5


def test_mirror_mode_edits_twin():
    ed = editor()
    ed.mirror = True
    ed.set_port(2, "wheel")  # port 2 (ML) and its twin 5 (MR)
    assert ed.draft_string == "lwllwl"
    assert mirror_port(1) == 6 and mirror_port(3) == 4
    ed.set_port(6, None)
    assert ed.draft_string == "nwllwn"
    assert ed.mirror_all() is False  # symmetric: the mirror image is the same
    ed.mirror = False
    ed.set_port(1, "wheel")
    assert ed.mirror_all() and ed.draft_string == "nwllww"


def test_undo_redo():
    ed = editor()
    assert not ed.can_undo and not ed.undo()
    ed.set_port(1, "wheel")
    ed.set_port(6, "wheel")
    assert ed.draft_string == "wllllw"
    assert ed.undo() and ed.draft_string == "wlllll"
    assert ed.undo() and ed.draft_string == "llllll"
    assert not ed.undo()
    assert ed.redo() and ed.draft_string == "wlllll"
    ed.set_port(3, "empty")  # a new edit clears the redo stack
    assert not ed.can_redo and not ed.redo()
    assert ed.draft_string == "wlnlll"


def test_invalid_draft_keeps_last_valid_design():
    ed = editor("lnnnnn")
    assert ed.set_port(1, "empty")
    assert not ed.valid and "at least one leg or wheel" in ed.error
    assert ed.draft_string == "nnnnnn"
    assert ed.design.to_string() == "lnnnnn"  # still runnable
    ed.set_port(4, "wheel")
    assert ed.valid and ed.design.to_string() == "nnnwnn"
    ed.undo()
    assert not ed.valid and ed.design.to_string() == "nnnwnn"  # last valid stays the newest valid one
    ed.undo()
    assert ed.valid and ed.design.to_string() == "lnnnnn"


def test_port_string_and_load():
    ed = editor()
    assert ed.load_string(" LWLLWL ") and ed.design.to_string() == "lwllwl"
    with pytest.raises(DesignError, match="expected 6 letters"):
        ed.load_string("lwl")
    with pytest.raises(DesignError, match="port 2 has 'x'"):
        ed.load_string("lxllll")
    assert ed.draft_string == "lwllwl"  # malformed strings change nothing
    assert ed.load_string("nnnnnn") and not ed.valid  # well-formed but no limbs: an invalid draft
    ed.load(Design.from_string("wllllw", name="wllllw"))
    assert ed.design.name == "wllllw" and ed.valid
    with pytest.raises(DesignError, match="out of range"):
        ed.set_port(7, "leg")
    with pytest.raises(DesignError, match="unknown"):
        ed.set_port(1, "tentacle")


@pytest.mark.parametrize("bad", ["", "../evil", "a/b", "x.json", ".hidden", "groups", "a b", "x" * 70])
def test_save_name_checks(tmp_path, bad):
    with pytest.raises(DesignError):
        check_save_name(bad, tmp_path)


def test_save_requires_confirmation_to_overwrite(tmp_path):
    d = Design.from_string("lwllwl")
    assert check_save_name("mine", tmp_path) == ("mine", False)
    path = save_design(d, "mine", tmp_path)
    assert Design.load(path).to_string() == "lwllwl" and Design.load(path).name == "mine"
    assert check_save_name("mine", tmp_path) == ("mine", True)
    with pytest.raises(NeedsConfirmation, match="confirm"):
        save_design(Design.from_string("llllll"), "mine", tmp_path)
    save_design(Design.from_string("llllll"), "mine", tmp_path, overwrite=True)
    assert Design.load(path).to_string() == "llllll"
