"""What a sweep is: one base config, named arms (config overrides against it), the seeds every arm runs on, and
the evaluation protocol each trial is judged by. Read from the command line and/or a YAML sweep file, checked
in full before any trial runs, and kept in the sweep's folder (``sweep.json``) so that running the same command
again resumes the same sweep, and a different one is refused instead of mixing two experiments in one report.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from modbot import files
from modbot.sweep.decide import DecisionRule
from modbot.sweep.figures import protocol_figures
from modbot.train.cli import SEED_FIELDS, parse_overrides, with_seed
from modbot.train.config import ConfigError, TrainConfig, config_with_overrides, load_config, read_yaml

SPEC_FILE = "sweep.json"
TRIALS_DIR = "trials"
ARM_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
# an override starts where a separator is followed by FIELD=, so a value may hold commas: select_height_cm=[2,10]
_OVERRIDE_START = re.compile(r",(?=\s*[A-Za-z_][\w.]*=)")


class SweepError(ValueError):
    """Bad sweep input: reported in one line (exit code 2), nothing written."""


class Arm(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str
    set: list[str] = Field(default_factory=list, description="FIELD=VALUE overrides against the base config")


class EvalProtocol(BaseModel):
    """Table 1's protocol (``modbot compare``'s defaults) plus extra design groups, each trial alike."""

    model_config = ConfigDict(extra="forbid")

    episodes: int = Field(10, ge=1)
    steps: int = Field(200, ge=1)
    seed: int = 0
    heights_cm: list[float] = Field(default_factory=lambda: [2.0, 10.0])
    seen_designs: list[str] = Field(default_factory=lambda: ["train"])
    unseen_designs: list[str] = Field(default_factory=lambda: ["test"])
    seen_terrains: list[str] = Field(default_factory=lambda: ["stairs", "curbs"])
    unseen_terrains: list[str] = Field(default_factory=lambda: ["staggered"])
    extra_designs: list[str] = Field(default_factory=list, description="--eval-design groups, rows of their own")
    terrain_draw: Literal["fixed", "episode"] = Field(
        "fixed", description="fixed: every episode of a row on the instance of the eval seed (the paper's protocol); "
        "episode: each episode its own evaluation draw, which no training, validation or selection uses")


class SweepSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")

    config: str = Field(description="the base preset or YAML file")
    set: list[str] = Field(default_factory=list, description="overrides of every arm (before the arm's own)")
    arms: list[Arm]
    seeds: list[int]
    eval: EvalProtocol = Field(default_factory=EvalProtocol)
    reuse: list[str] = Field(default_factory=list, description="other sweep folders whose finished trials of the "
                             "same recipe, seed and protocol are copied instead of trained again")
    decide: DecisionRule | None = Field(None, description="what would make an arm replace the first one, written "
                                        "before the trials run and applied by the report (``modbot.sweep.decide``)")
    base: dict = Field(default_factory=dict, description="the base config as resolved when the sweep started")

    def arm(self, name: str) -> Arm:
        return next(a for a in self.arms if a.name == name)

    def trial_config(self, arm: str, seed: int) -> TrainConfig:
        """The full config of one trial: the resolved base, the arm's overrides, and the seed in every seed field."""
        overrides = parse_overrides(with_seed(self.arm(arm).set, seed))
        return config_with_overrides({**self.base, "name": f"{arm}-s{seed}"}, overrides, f"arm {arm}")

    def trials(self) -> list[tuple[str, int]]:
        """Every (arm, seed), seed-major, so that the first trials to finish already pair."""
        return [(a.name, s) for s in self.seeds for a in self.arms]


def trial_dir(sweep_dir: Path, arm: str, seed: int) -> Path:
    return Path(sweep_dir) / TRIALS_DIR / f"{arm}-s{seed}"


def parse_seeds(text: str | int | list) -> list[int]:
    """``"0-5"`` (both ends included), ``"0,2,4"``, ``"0-2,7"``, an int or a list of ints -> sorted seeds."""
    if isinstance(text, bool):
        raise SweepError(f"--seeds {text!r}: expected a list or range of seeds, e.g. 0-5 or 0,2,4")
    if isinstance(text, int):
        return [text]
    if isinstance(text, list):
        parts = [str(x) for x in text]
    else:
        parts = [p.strip() for p in str(text).split(",") if p.strip()]
    seeds: set[int] = set()
    for part in parts:
        m = re.fullmatch(r"(\d+)(?:\s*-\s*(\d+))?", part)
        if m is None or (m.group(2) is not None and int(m.group(2)) < int(m.group(1))):
            raise SweepError(f"--seeds {text!r}: {part!r} is not a seed or a rising range; expected e.g. 0-5, "
                             "0,2,4 or 0-2,7 (non-negative integers)")
        lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
        seeds.update(range(lo, hi + 1))
    if not seeds:
        raise SweepError(f"--seeds {text!r}: no seeds; expected e.g. 0-5 or 0,2,4")
    return sorted(seeds)


def parse_arm(text: str) -> Arm:
    """``NAME`` or ``NAME:FIELD=VALUE[,FIELD=VALUE...]``, e.g. ``wide:designs=wide`` or
    ``lr:policy_opt.lr=1e-3,select_height_cm=[2,10]``."""
    name, _, rest = text.partition(":")
    overrides = [item.strip() for item in _OVERRIDE_START.split(rest)] if rest.strip() else []
    return Arm(name=name.strip(), set=overrides)


def _arms_from_file(value, path: Path) -> list[Arm]:
    """A sweep file's ``arms``: a mapping NAME -> overrides (a mapping FIELD: VALUE, a list of FIELD=VALUE, or
    nothing), or a list of ``NAME[:overrides]`` strings."""
    if isinstance(value, list):
        return [parse_arm(str(item)) for item in value]
    if not isinstance(value, dict):
        raise SweepError(f"sweep file {path}: arms must be a mapping NAME: {{FIELD: VALUE}} or a list of "
                         "NAME:FIELD=VALUE strings")
    arms = []
    for name, overrides in value.items():
        if overrides is None:
            items = []
        elif isinstance(overrides, dict):
            items = [f"{k}={json.dumps(v)}" for k, v in _flatten(overrides).items()]
        elif isinstance(overrides, list):
            items = [str(x) for x in overrides]
        else:
            raise SweepError(f"sweep file {path}: arm {name!r}: overrides must be a mapping or a list")
        arms.append(Arm(name=str(name), set=items))
    return arms


def _flatten(mapping: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in mapping.items():
        if isinstance(value, dict) and value:
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def read_sweep_file(path: str | Path) -> dict:
    """A YAML sweep file -> the spec's fields (config, set, arms, seeds, eval, reuse, decide)."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file {path}: no such file")
    try:
        data = read_yaml(path, what="sweep file")
    except ConfigError as err:
        raise SweepError(str(err)) from None
    allowed = {"config", "set", "arms", "seeds", "eval", "reuse", "decide"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise SweepError(f"sweep file {path}: unknown keys {unknown}; allowed: {', '.join(sorted(allowed))}")
    out = dict(data)
    if "arms" in out:
        out["arms"] = _arms_from_file(out["arms"], path)
    if "seeds" in out:
        out["seeds"] = parse_seeds(out["seeds"])
    if "reuse" in out and (not isinstance(out["reuse"], list) or not all(isinstance(r, str) for r in out["reuse"])):
        raise SweepError(f"sweep file {path}: reuse: expected a list of sweep folders, got {out['reuse']!r}")
    if isinstance(out.get("set"), dict):
        out["set"] = [f"{k}={json.dumps(v)}" for k, v in _flatten(out["set"]).items()]
    return out


def build_spec(fields: dict) -> SweepSpec:
    """Check everything a sweep will need before it starts: arm names, overrides, every trial's config."""
    try:
        spec = SweepSpec(**fields)
    except Exception as err:  # pydantic's message names the field
        raise SweepError(f"sweep: {err}".splitlines()[0] + (f" ({str(err).splitlines()[1].strip()})"
                                                            if len(str(err).splitlines()) > 1 else "")) from err
    if not spec.arms:
        raise SweepError("sweep: no arms; give --arm NAME[:FIELD=VALUE,...] (e.g. --arm base --arm "
                         "wide:designs=wide) or arms in the sweep file")
    names = [a.name for a in spec.arms]
    for name in names:
        if not ARM_NAME.match(name):
            raise SweepError(f"--arm {name!r}: an arm name is letters, digits, '_', '.' or '-' (it names folders)")
    if len(set(names)) != len(names):
        raise SweepError(f"--arm: arm names must differ (got {', '.join(names)})")
    for item in spec.set + [i for a in spec.arms for i in a.set]:
        if item.split("=", 1)[0].strip() in SEED_FIELDS:
            raise SweepError(f"--arm/--set {item!r}: the seed fields ({', '.join(SEED_FIELDS)}) come from --seeds")
    base = load_config(spec.config, parse_overrides(spec.set)).model_dump(mode="json")
    spec = spec.model_copy(update={"base": base})
    for arm in spec.arms:  # a bad override fails now, not hours into the sweep
        try:
            spec.trial_config(arm.name, spec.seeds[0])
        except ValueError as err:
            raise SweepError(f"--arm {arm.name}: {err}") from err
    from modbot.design.library import resolve_all
    from modbot.terrain import load_terrain_spec

    for group in (spec.eval.seen_designs, spec.eval.unseen_designs, *[[g] for g in spec.eval.extra_designs]):
        resolve_all(group)
    for terrain in spec.eval.seen_terrains + spec.eval.unseen_terrains:
        load_terrain_spec(terrain)
    for source in spec.reuse:
        load_spec(Path(source))  # a folder that is not a sweep fails now
    if spec.decide is not None:
        known = protocol_figures(spec.eval)
        unknown = spec.decide.unknown_figures(known)
        if unknown:
            raise SweepError(f"decide: no figure {unknown[0]!r} in this sweep's report; its figures are named like "
                             f"{known[0]!r}, {known[1]!r} or {known[-1]!r}")
    return spec


def load_spec(sweep_dir: Path) -> SweepSpec:
    path = Path(sweep_dir) / SPEC_FILE
    if not path.is_file():
        raise SweepError(f"{sweep_dir}: no {SPEC_FILE} there (not a sweep folder)")
    return SweepSpec(**json.loads(path.read_text()))


def reconcile(stored: SweepSpec, wanted: SweepSpec, sweep_dir: Path) -> SweepSpec:
    """The same command again resumes; more seeds or more arms extend the sweep (every arm then runs on every
    seed); a changed base, arm or protocol is refused: its trials would not be the experiment already half run."""
    where = f"{sweep_dir} holds a sweep"
    # the stored base as this code reads it: a config field added since, at its default, is the same experiment
    base = TrainConfig.model_validate(stored.base).model_dump(mode="json")
    if base != wanted.base:
        changed = sorted(k for k in set(base) | set(wanted.base) if base.get(k) != wanted.base.get(k))
        raise SweepError(f"{where} of another base config (differs in {', '.join(changed)}); use another --out, "
                         "or the base it started with")
    if stored.eval != wanted.eval:
        raise SweepError(f"{where} evaluated with another protocol ({stored.eval.model_dump()}); use another --out "
                         "or the same --eval-* options")
    arms = list(stored.arms)
    for arm in wanted.arms:
        old = next((a for a in stored.arms if a.name == arm.name), None)
        if old is None:
            arms.append(arm)
        elif old.set != arm.set:
            raise SweepError(f"{where} whose arm {arm.name!r} is {':'.join([arm.name, ','.join(old.set)])}, not "
                             f"{':'.join([arm.name, ','.join(arm.set)])}; give the new recipe another arm name")
    if stored.decide is not None and wanted.decide is not None and stored.decide != wanted.decide:
        raise SweepError(f"{where} whose decision rule is {stored.decide.model_dump()}: a rule is written before the "
                         "trials and is not changed after; use another --out for another rule")
    seeds = sorted(set(stored.seeds) | set(wanted.seeds))
    # where finished trials may be copied from does not change the experiment: the latest list holds; a rule
    # given to a sweep that had none is kept from then on
    return stored.model_copy(update={"arms": arms, "seeds": seeds, "reuse": wanted.reuse or stored.reuse,
                                     "decide": stored.decide or wanted.decide})


def save_spec(spec: SweepSpec, sweep_dir: Path) -> None:
    sweep_dir.mkdir(parents=True, exist_ok=True)
    path = sweep_dir / SPEC_FILE
    files.write_text(path, json.dumps(spec.model_dump(mode="json"), indent=1) + "\n")
