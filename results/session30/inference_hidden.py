"""Policy inference per control step (hexapod, batch 1, one thread, fast path) with the `paper` preset's policy at
hidden 32 and at hidden 64, timed in interleaved rounds; prints and writes `inference_hidden.json` beside itself.

Usage: python results/session30/inference_hidden.py
"""

import json
from pathlib import Path

import torch

from modbot.bench.learn import INFERENCE_CALLS, INFERENCE_REPEATS, controller_step, inference_inputs, timed_rounds
from modbot.learn import ModularPolicy, PolicyController
from modbot.train.config import load_config


def main() -> None:
    torch.set_num_threads(1)
    base = load_config("paper").policy
    wide = base.model_copy(update={"gnn": base.gnn.model_copy(update={"hidden": 64})})
    configs = {"hidden32": base, "hidden64": wide}
    states, heightmaps = inference_inputs("llllll")
    steps = {}
    for name, cfg in configs.items():
        torch.manual_seed(0)
        steps[name] = controller_step(PolicyController(ModularPolicy(cfg).eval(), "llllll"), states, heightmaps)
    timed = timed_rounds(steps, INFERENCE_CALLS, INFERENCE_REPEATS)
    out = {k: round(v["wall_ms"], 4) for k, v in timed.items()}
    out["ratio_64_to_32"] = round(out["hidden64"] / out["hidden32"], 3)
    out["rounds"] = {k: v["wall_ms_rounds"] for k, v in timed.items()}
    print(json.dumps(out, indent=1))
    (Path(__file__).parent / "inference_hidden.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
