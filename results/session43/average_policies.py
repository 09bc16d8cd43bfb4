"""One policy file whose weights are the mean of a run's per-iteration policies FIRST..LAST (`policies/iterNNN.pt`):
every floating-point tensor of the policy's state (weights, biases, batch-norm statistics) averaged, the rest of the
file (model, config, designs, the counters) taken from the last of them. A diagnosis of Session 43: does averaging
the iterations after the curriculum's ceiling keep what single iterations lose on the held-out designs?

    python results/session43/average_policies.py runs/s42-preset-s3 21 40 runs/s43-avg/s3-avg21-40.pt
"""

import argparse
from pathlib import Path

import torch

from modbot.train.checkpoint import atomic_save, load_policy_file


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a run directory with policies/iterNNN.pt")
    parser.add_argument("first", type=int, help="first iteration averaged")
    parser.add_argument("last", type=int, help="last iteration averaged (inclusive)")
    parser.add_argument("out", type=Path, help="the averaged policy file")
    args = parser.parse_args()
    if not 1 <= args.first <= args.last:
        raise SystemExit(f"first={args.first}, last={args.last}: need 1 <= first <= last")
    paths = [args.run / "policies" / f"iter{i:03d}.pt" for i in range(args.first, args.last + 1)]
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        raise SystemExit(f"missing policy files: {', '.join(missing)}")
    files = [load_policy_file(p) for p in paths]
    averaged = files[-1]
    states = [f["policy"]["state_dict"] for f in files]
    averaged["policy"]["state_dict"] = {
        key: torch.stack([s[key] for s in states]).mean(0) if value.is_floating_point() else value
        for key, value in states[-1].items()}
    averaged["averaged_iterations"] = [args.first, args.last]
    atomic_save(averaged, args.out)
    print(f"{args.out}: mean of {len(files)} policies, iterations {args.first}-{args.last}")


if __name__ == "__main__":
    main()
