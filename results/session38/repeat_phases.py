"""Repeat one phase of a training run from the same saved state and print a hash of what it produced each time.

``python results/session38/repeat_phases.py RUN_DIR model|policy|plan STEPS LOADS`` copies RUN_DIR (its last
checkpoint and data; ``policies/`` left out), resumes it with the trainer's own classes and repeats, once per entry of
the comma-separated LOADS (e.g. ``0,2,0``), with that many busy-loop processes beside it:

- ``model``: the first ensemble member's fit, STEPS Adam steps, from the same weights, optimiser and sampler state;
- ``policy``: the policy phase, STEPS steps, from the same policy, optimiser moments and RNG states;
- ``plan``: the planned-noise controller's plan (the on-policy data's noisy episodes, as a worker makes it) for
  lwllwl on 8 cm stairs, STEPS steps long, after another design's plan of another length in the same process.

One hash throughout means the phase gives the same bits whatever else the machine is doing; run the script twice
to compare processes. Session 38 used it to look for where two runs of one seed part (docs/results.md).
"""

import copy
import hashlib
import itertools
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import torch

from modbot.control.registry import make_controller
from modbot.design.design import Design
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain
from modbot.train.config import resume_config
from modbot.train.trainer import LATEST_POLICY, Trainer


def weights_digest(module: torch.nn.Module) -> str:
    digest = hashlib.sha256()
    for value in module.state_dict().values():
        digest.update(value.detach().contiguous().numpy().tobytes())
    return digest.hexdigest()[:16]


def model_repeats(trainer: Trainer, steps: int):
    datasets = [chunk for chunks in trainer.data.values() for chunk in chunks]
    fitter = trainer.model_trainers[0]
    start = (copy.deepcopy(fitter.model.state_dict()), copy.deepcopy(fitter.optimizer.state_dict()),
             fitter.generator.get_state())
    while True:
        fitter.model.load_state_dict(start[0])
        fitter.optimizer.load_state_dict(start[1])
        fitter.generator.set_state(start[2])
        result = fitter.fit(datasets, steps=steps)
        yield f"validation loss {result['best_val']:.8f}, weights {weights_digest(fitter.model)}"


def policy_repeats(trainer: Trainer, steps: int):
    trainer.config = trainer.config.model_copy(update={"policy_steps": steps})
    start = (copy.deepcopy(trainer.policy.state_dict()), copy.deepcopy(trainer.policy_opt_state),
             copy.deepcopy(trainer.rng.bit_generator.state), torch.get_rng_state())
    while True:
        trainer.policy.load_state_dict(start[0])
        trainer.policy_opt_state = copy.deepcopy(start[1])
        trainer.rng.bit_generator.state = copy.deepcopy(start[2])
        torch.set_rng_state(start[3])
        opt = trainer.optimise_policy()
        yield f"last imagined reward {opt.history[-1]['reward']:.8f}, weights {weights_digest(trainer.policy)}"


def plan_repeats(trainer: Trainer, steps: int):
    checkpoint = trainer.run_dir / LATEST_POLICY
    terrain = make_terrain("stairs", 8.0, 0)
    design, others = Design.from_string("lwllwl"), ["wllllw", "llwwll"]
    with Simulator(design, terrain) as sim:
        state = sim.reset(seed=3)
    for repeat in itertools.count():
        other = Design.from_string(others[repeat % 2])
        warmup = make_controller(f"planned:0.3:{checkpoint}", other, terrain=terrain, steps=50 + 37 * repeat)
        warmup.reset(repeat)
        with Simulator(other, terrain) as sim:
            warmup.act(sim.reset(seed=repeat))
        controller = make_controller(f"planned:0.3:{checkpoint}", design, terrain=terrain, steps=steps)
        controller.reset(7)
        controller.act(state)
        yield f"plan {hashlib.sha256(controller._plan.tobytes()).hexdigest()[:16]}"


def main() -> None:
    source, phase, steps = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    loads = [int(n) for n in sys.argv[4].split(",")]
    work = Path(tempfile.mkdtemp())
    try:
        shutil.copytree(source, work / "run", ignore=shutil.ignore_patterns("policies"))
        trainer = Trainer(resume_config(work / "run", []), work / "run", resume=True, progress=False)
        repeats = {"model": model_repeats, "policy": policy_repeats, "plan": plan_repeats}[phase](trainer, steps)
        for load in loads:
            busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(load)]
            try:
                print(f"{phase}, {load} busy processes beside: {next(repeats)}", flush=True)
            finally:
                for process in busy:
                    process.kill()
    finally:
        shutil.rmtree(work)


if __name__ == "__main__":
    main()
