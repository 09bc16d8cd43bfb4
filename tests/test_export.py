"""``modbot export`` and ``modbot.runtime``: the exported graph is the shipped policy, run without torch."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from modbot import paths
from modbot.cli import main
from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.export import export_policy
from modbot.learn import ModularPolicy, compile_batch, observe
from modbot.runtime import ExportedPolicyError, OnnxPolicy
from modbot.sim.config import SimConfig
from modbot.sim.layout import BODY_OBS_INDEX
from modbot.sim.rollout import run_episode
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain
from modbot.control.learned import load_policy_controller
from modbot.learn.policy_file import load_policy_file

torch.set_num_threads(1)
SHIPPED = paths.checkpoints_dir() / "modbot-paper.pt"
DESIGNS = ("llllll", "lwllwl")  # the hexapod (held out in training) and a wheeled training design
RUNTIME = Path(__file__).resolve().parent.parent / "modbot" / "runtime.py"


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("export")
    return {d: Path(export_policy(SHIPPED, Design.from_string(d), out / f"{d}.onnx")["output"]) for d in DESIGNS}


@pytest.fixture(scope="module")
def episodes() -> dict:
    """A recorded episode of the shipped policy (its float32 torch controller) per design, on 10 cm stairs."""
    out = {}
    for d in DESIGNS:
        design = Design.from_string(d)
        sim = Simulator(design, make_terrain("stairs", 10.0, 0), SimConfig())
        try:
            out[d] = run_episode(sim, load_policy_controller(SHIPPED, design), 120, seed=3)
        finally:
            sim.close()
    return out


def torch_reference(design: str, states: np.ndarray, heightmaps: np.ndarray) -> np.ndarray:
    """The shipped policy's own ``observe`` + ``act`` (mean action, one-step latency), evaluated in float64."""
    policy = ModularPolicy.from_checkpoint(load_policy_file(SHIPPED)["policy"]).eval().double()
    graph = compile_batch([design], 1)
    hidden, previous, actions = None, None, []
    with torch.no_grad():
        for s, h in zip(states, heightmaps):
            now = (torch.from_numpy(s).double()[None], torch.from_numpy(np.asarray(h, np.float64))[None])
            seen = previous or now
            previous = now
            action, hidden, _ = policy.act(observe(graph, graph.pack_state([seen[0]]), seen[1]), hidden, True)
            actions.append(graph.unpack_action(action)[0][0].numpy())
    return np.array(actions)


@pytest.mark.slow
@pytest.mark.parametrize("design", DESIGNS)
def test_runtime_reproduces_the_torch_policy_on_a_recorded_episode(exported, episodes, design):
    ep = episodes[design]
    runtime = OnnxPolicy(str(exported[design]))
    targets = np.array([runtime.step(s, h) for s, h in zip(ep.states[:-1], ep.heightmaps[:-1])])
    actions = targets / runtime.scale
    reference = torch_reference(design, ep.states[:-1], ep.heightmaps[:-1])
    assert np.abs(actions - reference).max() <= 1e-5
    # the float32 controller that drove the episode agrees to its own float32 spread (see modbot.learn.export_form)
    assert np.abs(actions - ep.actions).max() <= 1e-3
    assert np.abs(actions).max() > 0.1  # the policy moved: a zero graph would fail above, but say so plainly
    runtime.reset()  # a reset starts over: the same first action again
    assert np.allclose(runtime.step(ep.states[0], ep.heightmaps[0]), targets[0], atol=1e-12)


def test_metadata_records_the_layouts_and_the_action_scale(exported):
    import onnx

    model = onnx.load(str(exported["lwllwl"]))
    meta = {p.key: p.value for p in model.metadata_props}
    assert meta["modbot.format"] == "modbot-export/1" and meta["modbot.design"] == "lwllwl"
    obs, act = json.loads(meta["modbot.observation_layout"]), json.loads(meta["modbot.action_layout"])
    design = Design.from_string("lwllwl")
    assert obs["shape"] == [1, 5 + 4 * 6 + 2 * 3] and len(obs["fields"]) == obs["shape"][1]
    assert obs["fields"][:6] == ["body.roll", "body.pitch", "body.wx", "body.wy", "body.wz", "port1.leg.hip"]
    assert obs["fields"][11:14] == ["port2.wheel.steer", "port2.wheel.d_steer", "port2.wheel.d_drive"]
    assert obs["from_state"] == list(BODY_OBS_INDEX) + list(range(12, 12 + 4 * 6 + 2 * 3))
    speeds = {"leg": [j.max_speed for j in CATALOG.leg.joints], "wheel": [j.max_speed for j in CATALOG.wheel.joints]}
    assert act["scale_rad_s"] == [v for n in design.modules for v in speeds[n.type]]
    assert act["fields"][3:5] == ["port2.wheel.steer", "port2.wheel.drive"]
    hidden = json.loads(meta["modbot.recurrent_state"])["inputs"]
    # the mirror policy's state as its network runs it: the design's rows, then their mirror image's
    assert hidden == {"hidden_body": [2, 32], "hidden_leg": [8, 32], "hidden_wheel": [4, 32]}
    assert json.loads(meta["modbot.control"])["latency_steps"] == 1
    graph_inputs = {i.name for i in model.graph.input}
    assert graph_inputs == {"observation", "heightmap", *hidden}


def test_runtime_reads_the_observed_entries_and_scales_actions_to_velocity_targets(exported):
    runtime = OnnxPolicy(str(exported["llllll"]), latency=False)
    state = np.arange(12 + 36, dtype=float) / 10
    obs = runtime.observation(state)
    assert np.array_equal(obs[:5], state[list(BODY_OBS_INDEX)]) and np.array_equal(obs[5:], state[12:])
    heightmap = np.full((21, 21), -0.19)
    targets = runtime.step(state, heightmap)
    assert np.allclose(targets, runtime.last_action * np.tile([j.max_speed for j in CATALOG.leg.joints], 6))
    assert np.all(np.abs(runtime.last_action) <= 1)
    runtime.reset()  # without latency, the observation path gives the same step
    assert np.allclose(runtime.step_observation(obs, heightmap), targets, atol=1e-12)


def test_runtime_keeps_its_own_copy_of_the_delayed_reading(exported):
    """With the one-step latency the runtime acts on the previous reading; a caller reusing its arrays in place
    (as a robot's driver loop does) must not change what the next step sees."""
    rng = np.random.default_rng(1)
    states = rng.normal(0, 0.2, size=(3, 48))
    heightmaps = rng.normal(-0.19, 0.02, size=(3, 21, 21))
    fresh = OnnxPolicy(str(exported["llllll"]))
    expected = [fresh.step(s.copy(), h.copy()) for s, h in zip(states, heightmaps)]
    reused = OnnxPolicy(str(exported["llllll"]))
    state, heightmap = np.empty(48), np.empty((21, 21))
    for s, h, want in zip(states, heightmaps, expected):
        state[:], heightmap[:] = s, h
        assert np.array_equal(reused.step(state, heightmap), want)
        state[:], heightmap[:] = 0.0, 0.0  # the caller overwrites its buffers before the next reading
    assert not np.allclose(expected[1], expected[2])  # the steps differ, so a stale reading would show


def test_runtime_refuses_wrong_inputs_and_files(exported, tmp_path):
    runtime = OnnxPolicy(str(exported["llllll"]))
    with pytest.raises(ExportedPolicyError, match="state: expected 48 values for design llllll"):
        runtime.step(np.zeros(47), np.zeros((21, 21)))
    with pytest.raises(ExportedPolicyError, match="heightmap: expected 21 x 21"):
        runtime.step(np.zeros(48), np.zeros((20, 20)))
    with pytest.raises(ExportedPolicyError, match="observation: expected 41 values"):
        runtime.step_observation(np.zeros(48), np.zeros((21, 21)))
    import onnx

    model = onnx.load(str(exported["llllll"]))
    del model.metadata_props[:]
    onnx.save(model, str(tmp_path / "bare.onnx"))
    with pytest.raises(ExportedPolicyError, match="not a modbot export"):
        OnnxPolicy(str(tmp_path / "bare.onnx"))


def test_runtime_needs_neither_torch_nor_the_rest_of_modbot(exported, tmp_path):
    """Copied onto a robot, runtime.py runs with torch and every other modbot module unimportable."""
    script = textwrap.dedent(f"""
        import importlib.abc, importlib.util, sys
        import numpy, onnxruntime  # what the runtime may use, imported first to see what it adds
        before = set(sys.modules)

        class Refuse(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("torch", "modbot", "pybullet", "scipy"):
                    raise ImportError("refused: " + name)
                return None

        sys.meta_path.insert(0, Refuse())
        spec = importlib.util.spec_from_file_location("runtime", {str(RUNTIME)!r})
        runtime = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(runtime)
        policy = runtime.OnnxPolicy({str(exported["llllll"])!r})
        targets = policy.step(numpy.zeros(48), numpy.full((21, 21), -0.19))
        added = sorted(m for m in set(sys.modules) - before if m.split(".")[0] not in sys.stdlib_module_names)
        print(len(targets), added)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "18 []"


def test_torchscript_export_matches_the_onnx_graph(exported, tmp_path):
    path = tmp_path / "lwllwl.ts"
    assert main(["export", str(SHIPPED), "--design", "lwllwl", "-o", str(path)]) == 0
    extra = {"modbot.json": ""}
    module = torch.jit.load(str(path), _extra_files=extra)
    meta = json.loads(extra["modbot.json"])
    assert meta["modbot.design"] == "lwllwl"
    runtime = OnnxPolicy(str(exported["lwllwl"]), latency=False)
    gen = np.random.default_rng(0)
    obs, heightmap = 0.2 * gen.standard_normal(35), -0.2 + 0.05 * gen.standard_normal((21, 21))
    targets = runtime.step_observation(obs, heightmap)
    shapes = json.loads(meta["modbot.recurrent_state"])["inputs"].values()
    hidden = [torch.zeros(s, dtype=torch.float64) for s in shapes]
    out = module(torch.from_numpy(obs)[None], torch.from_numpy(heightmap)[None], *hidden)
    assert np.allclose(out[0][0].numpy() * runtime.scale, targets, atol=1e-9)


def test_export_cli_refuses_bad_input_and_writes_nothing(tmp_path, capsys):
    cases = [(["--design", "llllll", "-o", str(tmp_path / "p.bin")], "names no format"),
             (["--design", "train", "-o", str(tmp_path / "p.onnx")], "names 3 designs"),
             (["--design", "llllll", "-o", str(tmp_path / "p.onnx"), "--format", "torchscript"], None)]
    for args, message in cases[:2]:
        assert main(["export", str(SHIPPED), *args]) == 2
        assert message in capsys.readouterr().err
    assert main(["export", str(tmp_path / "missing.pt"), "--design", "llllll", "-o", str(tmp_path / "p.onnx")]) == 2
    assert "file not found" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    assert main(["export", str(SHIPPED), *cases[2][0]]) == 0  # --format wins over the suffix
    torch.jit.load(str(tmp_path / "p.onnx"))


def test_export_benchmark_figures(tmp_path):
    from modbot.bench.export import benchmark_export

    r = benchmark_export(calls=5, repeats=2)
    assert [d["design"] for d in r["designs"]] == ["llllll", "lwllwl"] and r["machine"]["threads"] == 1
    for d in r["designs"]:
        assert d["runtime_ms_per_step"] > 0 and d["torch_fast_ms_per_step"] > 0 and len(d["runtime_ms_rounds"]) == 2
        assert d["runtime_to_torch_fast"] == pytest.approx(d["runtime_ms_per_step"] / d["torch_fast_ms_per_step"],
                                                           rel=1e-2)
        assert d["dtype"] == "float64"
    assert r["goal"]["met_wall"] == (r["designs"][0]["runtime_ms_per_step"] <= 0.2)


def test_export_form_is_the_policy_in_fewer_operators():
    """Each rewrite (normalisers and batch norm folded, gather-form encoder, fused GRU) is exact algebra: the
    rewritten float64 policy gives the original's actions and recurrent state to float64 rounding."""
    from modbot.learn import Observation
    from modbot.learn.export_form import FusedGRUCell, GatherHeightmapEncoder, export_form

    policy = ModularPolicy.from_checkpoint(load_policy_file(SHIPPED)["policy"]).eval().double()
    rewritten = export_form(policy)
    assert isinstance(rewritten.net.heightmap_encoder, GatherHeightmapEncoder)
    assert all(isinstance(u, FusedGRUCell) for u in rewritten.net.updates.values())
    graph = compile_batch(["lwllwl", "llllll"], 1)
    gen = torch.Generator().manual_seed(0)
    nodes = {t: torch.randn(graph.rows[t], n, generator=gen, dtype=torch.float64)
             for t, n in {"body": 5, "leg": 6, "wheel": 3}.items()}
    heightmap = 0.1 * torch.randn(2, 21, 21, generator=gen, dtype=torch.float64)
    hidden = {t: torch.randn(graph.rows[t], policy.hidden_size, generator=gen, dtype=torch.float64)
              for t in graph.rows}
    with torch.no_grad():
        mean, _, h = policy.distribution(Observation(graph, nodes, heightmap), hidden)
        mean2, _, h2 = rewritten.distribution(Observation(graph, nodes, heightmap), hidden)
    for t in ("leg", "wheel"):
        assert torch.allclose(mean[t], mean2[t], rtol=0, atol=1e-11)
        assert mean[t].abs().max() > 0.05  # the inputs drive the policy: equal zeros would prove nothing
    for t in h:
        assert torch.allclose(h[t], h2[t], rtol=0, atol=1e-11)


def test_fused_gru_cell_is_the_gru_cell():
    from modbot.learn.export_form import FusedGRUCell

    cell = torch.nn.GRUCell(7, 5).double()
    x, h = torch.randn(4, 7, dtype=torch.float64), torch.randn(4, 5, dtype=torch.float64)
    with torch.no_grad():
        assert torch.allclose(FusedGRUCell(cell)(x, h), cell(x, h), rtol=0, atol=1e-14)
