"""Trials another sweep already ran. A trial is its full training config, its seed and the protocol that judges it;
when another sweep holds a finished trial with the same three (an arm of the same recipe under another name or
another base config spelling it out), its folder is copied instead of training it again, which on a laptop is half
an hour or more a trial. The copy records where it came from (``reused.json``)."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

from modbot import files
from modbot.sweep.spec import SweepError, SweepSpec, load_spec, trial_dir
from modbot.sweep.trial import trial_done

KEPT = ("table1.json", "trial.json", "progress.json", "metrics.csv", "events.csv", "curves.png", "config.yaml",
        "environment.json", "selection.json", "policy-best.pt")
"""What a finished trial keeps (the rest, data and resume state, is not needed once it is evaluated)."""
REUSED = "reused.json"


def _recipe(spec: SweepSpec, arm: str, seed: int) -> dict:
    """What the trial computes: its config but for its name (the arm's) and the worker count (any gives the same)."""
    data = spec.trial_config(arm, seed).model_dump(mode="json")
    data.pop("name", None)
    data.pop("workers", None)
    return data


def find_reusable(spec: SweepSpec, arm: str, seed: int, sources: list[Path]) -> Path | None:
    """A finished trial folder in ``sources`` (sweep folders) with this trial's recipe, seed and protocol."""
    want = _recipe(spec, arm, seed)
    for source in sources:
        other = load_spec(source)
        if other.eval != spec.eval or seed not in other.seeds:
            continue
        for candidate in other.arms:
            folder = trial_dir(source, candidate.name, seed)
            if trial_done(folder) and _recipe(other, candidate.name, seed) == want:
                return folder
    return None


def reuse_trials(spec: SweepSpec, sweep_dir: Path, sources: list[Path],
                 say: Callable[[str], None] = print) -> list[tuple[str, int]]:
    """Copy every trial of ``spec`` that has not started here and that a source sweep finished; -> the copied."""
    for source in sources:
        if Path(source).resolve() == Path(sweep_dir).resolve():
            raise SweepError(f"reuse {source}: that is this sweep's own folder")
    copied = []
    for arm, seed in spec.trials():
        dest = trial_dir(sweep_dir, arm, seed)
        if dest.exists():  # finished, or started here: this sweep's own
            continue
        source = find_reusable(spec, arm, seed, [Path(s) for s in sources])
        if source is None:
            continue
        partial = dest.with_name(dest.name + ".copying")
        shutil.rmtree(partial, ignore_errors=True)
        partial.mkdir(parents=True)
        for name in KEPT:
            if (source / name).exists():
                files.copy_file(source / name, partial / name)
        files.write_text(partial / REUSED, json.dumps({"from": str(source), "arm": source.name.rsplit("-s", 1)[0],
                                                       "seed": seed}, indent=1) + "\n")
        partial.rename(dest)  # whole or not at all: a cut copy leaves only the .copying folder
        copied.append((arm, seed))
        say(f"trial {arm}-s{seed}: the same recipe, seed and protocol as {source}; copied, not trained again")
    return copied
