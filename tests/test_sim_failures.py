"""Designs and terrains the simulator cannot build fail in one line that names them (exit code 2), in this
process and from worker processes alike; PyBullet's import banner is silenced."""

import os
import subprocess
import sys

import pytest

from modbot.cli import main
from modbot.design.design import Design
from modbot.sim import simulator
from modbot.sim.simulator import SimulationBuildError, Simulator, pb, urdf_path
from modbot.terrain import make_terrain


def _eval(design: str, workers: int) -> list[str]:
    return ["eval", "--controller", "tripod", "--design", design, "--terrain", "flat", "--episodes", "2",
            "--steps", "5", "--workers", str(workers), "--quiet"]


def test_a_urdf_pybullet_rejects_names_the_design(monkeypatch, capsys):
    monkeypatch.setattr(simulator, "_urdf_text", lambda ports: "<robot name='broken'><link name=\n")
    with pytest.raises(SimulationBuildError, match="design lnlnln: the simulator cannot load its URDF"):
        Simulator(Design.from_string("lnlnln"), make_terrain("flat", 0))
    assert main(_eval("lnlnln", 1)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "design lnlnln" in err[0] and "Traceback" not in err[0]


def test_a_terrain_pybullet_rejects_names_the_terrain(monkeypatch):
    def refuse(*args, **kwargs):
        raise pb.error("createCollisionShapeArray failed.")

    monkeypatch.setattr(simulator, "build_terrain", refuse)
    with pytest.raises(SimulationBuildError, match="terrain stairs.*cannot build it"):
        Simulator(Design.from_string("llllll"), make_terrain("stairs", 4.0))


@pytest.mark.slow
def test_a_worker_that_cannot_build_gives_one_line_and_exit_2(tmp_path):
    """A failure inside a worker process (here: the URDF cannot be stored, the cache folder is a file) reaches
    the command as the worker's one-line error, not the pool's traceback."""
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    run = subprocess.run([sys.executable, "-m", "modbot.cli", *_eval("lwlwlw", 2)], capture_output=True, text=True,
                         env={**os.environ, "MODBOT_CACHE": str(blocker)}, timeout=300)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith("modbot eval: error: design lwlwlw: cannot store its URDF")
    assert "pybullet build time" not in run.stdout + run.stderr


def test_the_urdf_cache_never_trusts_a_file_it_did_not_write(tmp_path, monkeypatch):
    monkeypatch.setenv("MODBOT_CACHE", str(tmp_path))
    design = Design.from_string("llllll")
    path = urdf_path(design)
    assert path.parent == tmp_path / "urdf" and (path.parent.stat().st_mode & 0o777) == 0o700
    good = path.read_text()
    assert path.name.startswith("llllll-") and len(path.stem) == len("llllll-") + 32  # keyed on the contents
    path.write_text(good.replace('<mass value="3.4"/>', '<mass value="34.0"/>'))  # a planted 34 kg body
    assert urdf_path(design) == path and path.read_text() == good
    with Simulator(design, make_terrain("flat", 0)) as sim:
        assert pb.getDynamicsInfo(sim.robot, -1, physicsClientId=sim.client)[0] == pytest.approx(3.4)


@pytest.mark.slow
def test_commands_print_no_pybullet_banner(tmp_path):
    out = str(tmp_path / "design.urdf")
    for args in (["urdf", "lwllwl", "-o", out], _eval("lwllwl", 1)):
        run = subprocess.run([sys.executable, "-m", "modbot.cli", *args], capture_output=True, text=True,
                             timeout=300)
        assert run.returncode == 0, run.stderr
        assert "pybullet build time" not in run.stdout + run.stderr
    check = subprocess.run([sys.executable, "-c", "import modbot.cli, sys; modbot.cli.main(['urdf', 'llllll', "
                            f"'-o', '{out}']); print('pybullet' in sys.modules)"], capture_output=True, text=True,
                           timeout=300)
    assert check.stdout.strip().endswith("False")  # `modbot urdf` does not even import PyBullet
