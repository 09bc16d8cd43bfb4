"""Every kind of bad input the command line takes: one line on stderr naming it, exit code 2, nothing written.

Each case builds its input in an empty folder, runs ``modbot`` in this process, and checks that the folder holds
afterwards exactly what the case put there.
"""

import json
import os
from pathlib import Path

import pytest
import torch
import yaml

from modbot.cli import main
from modbot.learn import ModularPolicy, PolicyConfig
from modbot.learn.policy_file import policy_file
from modbot.train.config import TrainConfig


def _policy_data() -> dict:
    config = PolicyConfig.model_validate({"gnn": {"hidden": 8, "update": "gru"}})
    return policy_file(ModularPolicy(config), None, TrainConfig().model_dump(mode="json"), ["lwllwl"], ["flat"])


def _save(data, path: Path) -> str:
    torch.save(data, path)
    return str(path)


def deep_design(d: Path) -> list[str]:
    (d / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    return ["urdf", str(d / "deep.json"), "-o", str(d / "out.urdf")]


def urdf_into_directory(d: Path) -> list[str]:
    (d / "folder").mkdir()
    return ["urdf", "lwllwl", "-o", str(d / "folder")]


def urdf_into_proc(d: Path) -> list[str]:
    return ["urdf", "lwllwl", "-o", "/proc/version"]


def huge_terrain(d: Path) -> list[str]:
    spec = json.loads((Path(__file__).parent.parent / "terrains" / "flat.json").read_text())
    (d / "wide.json").write_text(json.dumps({**spec, "width": 1e9}))
    return ["eval", "--controller", "zero", "--design", "lwllwl", "--terrain", str(d / "wide.json"),
            "--episodes", "1", "--steps", "2", "--out", str(d / "rows.json")]


def _eval_with(path: str, d: Path) -> list[str]:
    return ["eval", "--controller", path, "--design", "lwllwl", "--terrain", "flat", "--episodes", "1",
            "--steps", "2", "--out", str(d / "rows.json")]


def checkpoint_config_disagrees(d: Path) -> list[str]:
    data = _policy_data()
    data["policy"]["config"]["gnn"]["hidden"] = 16  # the weights are 8 wide
    return _eval_with(_save(data, d / "wide.pt"), d)


def checkpoint_missing_key(d: Path) -> list[str]:
    data = _policy_data()
    del data["policy"]["state_dict"]
    return _eval_with(_save(data, d / "incomplete.pt"), d)


def checkpoint_nan_weights(d: Path) -> list[str]:
    data = _policy_data()
    first = next(k for k, v in data["policy"]["state_dict"].items() if v.is_floating_point())
    data["policy"]["state_dict"][first].fill_(float("nan"))
    return _eval_with(_save(data, d / "nan.pt"), d)


def checkpoint_torn(d: Path) -> list[str]:
    _save(_policy_data(), d / "whole.pt")
    raw = (d / "whole.pt").read_bytes()
    (d / "torn.pt").write_bytes(raw[:len(raw) // 2])
    return _eval_with(str(d / "torn.pt"), d)


def _train(d: Path, *sets: str) -> list[str]:
    return ["train", "--config", "smoke", "--run-dir", str(d / "run"), "--quiet",
            *[x for s in sets for x in ("--set", s)]]


def resume_torn_config(d: Path) -> list[str]:
    run = d / "run"
    run.mkdir()
    full = TrainConfig().model_dump(mode="json")
    torch.save({"config": full}, run / "run-state.pt")
    text = yaml.safe_dump(full, sort_keys=False)
    (run / "config.yaml").write_text(text[:len(text) // 3].rsplit("\n", 1)[0] + "\n")  # cut at a line end
    return ["train", "--resume", str(run), "--quiet"]


CASES = {
    "100k-deep design JSON": (deep_design, "too long for a design"),
    "urdf -o a directory": (urdf_into_directory, "is a directory"),
    "urdf -o /proc/version": (urdf_into_proc, "/proc/version"),
    "terrain width 1e9": (huge_terrain, "width"),
    "checkpoint config disagrees with weights": (checkpoint_config_disagrees, "disagree"),
    "checkpoint missing a key": (checkpoint_missing_key, "missing state_dict"),
    "checkpoint with NaN weights": (checkpoint_nan_weights, "non-finite"),
    "torn checkpoint": (checkpoint_torn, "cannot be read safely"),
    "--set designs=[lwllwl": (lambda d: _train(d, "designs=[lwllwl"), "not valid YAML"),
    "--set iterations=3 iterations.x=1": (lambda d: _train(d, "iterations=3", "iterations.x=1"), "iterations"),
    "--set iterations=true": (lambda d: _train(d, "iterations=true"), "a number is needed"),
    "--set model.lr=yes": (lambda d: _train(d, "model.lr=yes"), "model.lr"),
    "--set terrains=[moon]": (lambda d: _train(d, "terrains=[moon]"), "moon"),
    "--resume with a torn config.yaml": (resume_torn_config, "lacks field"),
    "--episodes 0": (lambda d: _eval_with("tripod", d)[:-4] + ["--episodes", "0"], "--episodes"),
    "--out a directory": (lambda d: (d / "out").mkdir() or _eval_with("tripod", d)[:-1] + [str(d / "out")],
                          "is a directory"),
    "train --export a directory": (lambda d: (d / "exp").mkdir() or _train(d) + ["--export", str(d / "exp")],
                                   "is a directory"),
}


def _listing(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_size for p in folder.rglob("*")}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_one_line_exit_2_and_writes_nothing(case, tmp_path, capsys, monkeypatch):
    make, expected = CASES[case]
    monkeypatch.chdir(tmp_path)  # a default output (e.g. PORTSTRING.urdf) would land here
    argv = make(tmp_path)
    before = _listing(tmp_path)
    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse's refusals
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert expected in lines[0], lines[0]
    assert "Traceback" not in err
    assert _listing(tmp_path) == before, "something was written"
    assert not os.path.exists("/proc/version.urdf")
