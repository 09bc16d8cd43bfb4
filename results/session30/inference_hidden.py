"""Policy inference per control step (hexapod, batch 1, one thread, fast path) with the `paper` preset's policy at
hidden 32 and at hidden 64, timed in interleaved rounds; prints and writes `inference_hidden.json` beside itself.

Usage: python results/session30/inference_hidden.py
"""

import json
from pathlib import Path

import torch

from modbot.bench.learn import INFERENCE_CALLS, INFERENCE_REPEATS, _timed_rounds, _stairs
from modbot.learn import ModularPolicy, PolicyController
from modbot.learn.data import standing_states
from modbot.train.config import load_config


def main() -> None:
    torch.set_num_threads(1)
    base = load_config("paper").policy
    wide = base.model_copy(update={"gnn": base.gnn.model_copy(update={"hidden": 64})})
    configs = {"hidden32": base, "hidden64": wide}
    states = standing_states("llllll", 64, seed=1).double().numpy()
    heightmaps = _stairs().sample(torch.linspace(-1, 1, 64), torch.zeros(64), torch.zeros(64),
                                  torch.full((64,), 0.2)).double().numpy()
    steps = {}
    for name, cfg in configs.items():
        torch.manual_seed(0)
        ctrl = PolicyController(ModularPolicy(cfg).eval(), "llllll")
        counter = [0]

        def fn(ctrl=ctrl, counter=counter) -> None:
            counter[0] = (counter[0] + 1) % 64
            ctrl(states[counter[0]], heightmaps[counter[0]])
        steps[name] = fn
    timed = _timed_rounds(steps, INFERENCE_CALLS, INFERENCE_REPEATS)
    out = {k: round(v["wall_ms"], 4) for k, v in timed.items()}
    out["ratio_64_to_32"] = round(out["hidden64"] / out["hidden32"], 3)
    out["rounds"] = {k: v["wall_ms_rounds"] for k, v in timed.items()}
    print(json.dumps(out, indent=1))
    (Path(__file__).parent / "inference_hidden.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
