"""The full, typed description of a training run. Every run dumps it (with seed and package version) so that
it can be reproduced exactly; YAML presets in ``modbot/train/presets/`` are partial overrides of these defaults.
"""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, Field, NonNegativeFloat, ValidationError, model_validator

from modbot.learn import DynamicsConfig, EnsembleDraw, ModelTrainConfig, PolicyConfig, PolicyOptConfig, RewardConfig
from modbot.sim.config import NoiseConfig, SimConfig

PRESETS_DIR = Path(__file__).parent / "presets"


class ConfigError(ValueError):
    """A config file or field that cannot be used; the message names the field and what is allowed."""


class DataConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    initial_episodes: int = Field(16, ge=1, description="random spline episodes per design before iteration 1")
    initial_steps: int = Field(100, ge=2, description="control steps of each random episode (the paper: 100)")
    spline_scale: float = Field(0.6, gt=0, description="std of the spline knots, fraction of max joint speed "
                                "(large values tumble the robot within a few steps)")
    policy_episodes: int = Field(4, ge=0, description="deterministic policy episodes per design × terrain level")
    noisy_episodes: int = Field(4, ge=0, description="model-planned + correlated-noise episodes per design × level")
    tripod_episodes: int = Field(0, ge=0, description="hand-made tripod/differential-drive episodes per design × "
                                 "level each iteration, model data (start states only with tripod_start_states): the "
                                 "model sees feet and wheels get over features the policy does not yet climb")
    tripod_start_states: bool = Field(False, description="keep states of the tripod episodes as policy start "
                                      "states too: BPTT also starts part-way up the steps the tripod climbed")
    policy_steps: int = Field(100, ge=2, description="control steps of each on-policy episode")
    action_noise: float = Field(0.3, ge=0,
                                description="std of the correlated noise on planned actions (fraction of max speed)")
    start_states_per_design: int = Field(256, ge=1,
                                         description="simulated start states kept per design for policy optimisation")
    top_level_share: float = Field(0.0, ge=0, lt=1, description="share of each design's policy start states "
                                   "drawn (with replacement) from its top curriculum level once it has climbed "
                                   "above flat ground; 0: as collected (every level reached gets as many episodes)")
    face_forward: bool = Field(True, description="turn start states to heading 0 (the policy does not observe "
                               "heading: starts facing every way would cancel the forward reward's gradient)")
    start_yaw_spread: float = Field(0.0, ge=0, le=1.5, description="turn each start state (after face_forward) by "
                                    "a fresh uniform angle in ± this each iteration, rad: on features the heightmap "
                                    "shows the turn, and the forward and yaw rewards pay for steering back")


class CurriculumConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    step_cm: float = Field(2.0, gt=0, description="feature height added per level, cm (the paper: 2)")
    max_cm: float = Field(12.0, ge=0, description="highest level, cm")
    threshold_m: float = Field(2.0, ge=0, description="mean eval distance (top level, all terrains) a design must "
                               "reach to go up a level, m")
    per_design: bool = Field(False, description="each design goes up on its own pass (the paper's Algorithm 1); "
                             "False: all together, once every design passes (the paper's text)")
    allowed_lagging: int = Field(0, ge=0, description="without per_design: designs that may stay below the "
                                 "threshold while all still go up together (0: every one must pass, the paper's "
                                 "text), so one design that lags cannot hold the others on a level")
    start_cm: float = Field(0.0, ge=0, description="level the curriculum starts at, cm (the paper: 0, flat); every "
                            "level below it is in the mix from the start")

    @model_validator(mode="after")
    def _start_within_range(self) -> CurriculumConfig:
        if self.start_cm > self.max_cm:
            raise ValueError(f"start_cm ({self.start_cm}) must not exceed max_cm ({self.max_cm})")
        return self

    @model_validator(mode="after")
    def _lagging_only_when_together(self) -> CurriculumConfig:
        if self.per_design and self.allowed_lagging:
            raise ValueError(f"allowed_lagging ({self.allowed_lagging}) is for designs going up together; with "
                             "per_design each design goes up on its own pass, so leave allowed_lagging at 0")
        return self


class TrainConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field("run", description="run name, used for the run directory and checkpoint names")
    seed: int = Field(0, description="seed of the initial weights, the terrains, the simulated episodes' starts and "
                      "noise, and the buffer's draws (model.seed and policy_opt.seed seed the model fit and the policy "
                      "optimiser; `modbot train --seed N` sets all three)")
    designs: list[str] = Field(default_factory=lambda: ["wllllw", "lwllwl", "llwwll"],
                               description="training designs: names, groups or port strings")
    terrains: list[str] = Field(default_factory=lambda: ["stairs", "curbs"], description="training terrain specs")
    iterations: int = Field(10, ge=1, description="MBRL iterations (model → policy → data)")
    workers: int | None = Field(None, ge=1, description="simulation worker processes (default: one per core)")
    torch_threads: int = Field(1, ge=1, description="torch threads in the trainer (1 while simulation runs beside)")
    init_checkpoint: str | None = Field(None, description="start from this policy/model checkpoint (fine-tuning)")
    ensemble_size: int = Field(1, ge=1, description="dynamics models trained side by side; policy rollouts draw "
                               "one per imagined step, so the policy cannot exploit one model's errors")
    ensemble_draw: EnsembleDraw = Field("random", description="which member answers an imagined step: random (one "
                                        "per step) or least_progress (every member, each sample taking the one "
                                        "that moves its body least along +x; needs ensemble_size >= 2)")
    model_steps_first: int = Field(1000, ge=0, description="model gradient steps in iteration 1 (later: model.steps)")
    policy_steps: int = Field(200, ge=1, description="policy optimisation steps per iteration")
    policy_noise_per_iteration: bool = Field(False, description="seed each iteration's policy optimiser (buffer "
                                             "and validation draws, action and observation noise, port trades) from "
                                             "policy_opt.seed and the iteration; off, every iteration replays the "
                                             "draws of policy_opt.seed, as the shipped checkpoint was trained")
    design_balance_m: float | None = Field(None, gt=0, description="weigh each design's policy loss by "
                                           "exp(-d / this) of its last eval distance d (m), scaled to mean 1, so "
                                           "designs that lag behind pull harder (None: equal weights, eq. 2)")
    restart_margin_m: float | None = Field(None, ge=0, description="if the iteration's eval distance falls this far "
                                           "below policy-best.pt's on the same curriculum level, the next "
                                           "iteration starts from policy-best.pt (None: always from the latest)")
    sim: SimConfig = Field(default_factory=SimConfig)
    noise: NoiseConfig = Field(default_factory=NoiseConfig, description="sensor noise in simulated policy runs")
    data: DataConfig = Field(default_factory=DataConfig)
    curriculum: CurriculumConfig = Field(default_factory=CurriculumConfig)
    model: ModelTrainConfig = Field(default_factory=ModelTrainConfig)
    dynamics: DynamicsConfig = Field(default_factory=DynamicsConfig)
    policy: PolicyConfig = Field(default_factory=PolicyConfig)
    policy_opt: PolicyOptConfig = Field(default_factory=PolicyOptConfig)
    reward: RewardConfig = Field(default_factory=RewardConfig)
    eval_episodes: int = Field(4, ge=1, description="deterministic episodes per design × terrain at the top level "
                               "each iteration (curriculum test, logged distance, and on-policy data)")
    eval_steps: int = Field(200, ge=1, description="control steps of each evaluation episode")
    select_top: int = Field(0, ge=0, description="at the end, re-evaluate the policies of this many best iterations "
                            "(select_episodes each, same starts for all) and keep the winner as policy-best.pt "
                            "(0: keep the iteration with the best single eval); above 0, every iteration's "
                            "policy is kept in policies/")
    select_episodes: int = Field(10, ge=1, description="episodes per design × terrain of that final re-evaluation")
    select_designs: list[str] = Field(default_factory=list, description="validation designs (names, groups or "
                                      "port strings) that the final re-evaluation scores beside the training "
                                      "designs, all alike; neither a training nor a test design nor the mirror "
                                      "image of one (needs select_height_cm)")
    select_height_cm: NonNegativeFloat | list[NonNegativeFloat] | None = Field(
        None, description="feature height(s) of that re-evaluation, cm; with several, the winner has the best mean "
                          "over all (None: the final curriculum level; Table 1 is at 2 and 10)")

    @model_validator(mode="after")
    def _least_progress_needs_members(self) -> TrainConfig:
        if self.ensemble_draw == "least_progress" and self.ensemble_size < 2:
            raise ValueError(f"ensemble_draw least_progress compares the members' answers, so it needs ensemble_size "
                             f">= 2 (got {self.ensemble_size})")
        return self

    def dump(self, path: Path) -> None:
        path.write_text(yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False))


def _merge(base: dict, override: dict) -> dict:
    out = dict(base)
    for key, value in override.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def resolve_init_checkpoint(value: str | None, base: Path, source: str) -> str | None:
    """An ``init_checkpoint`` as an absolute path to an existing file, never relative to the working directory
    by accident: a relative path is looked up under ``base`` (the modbot home for presets, a YAML file's own
    folder, the working directory for a ``--set`` the user typed), then under the modbot home. A file that is
    not there raises ConfigError, before a run writes anything."""
    if not value:
        return None
    from modbot import paths

    path = Path(value).expanduser()
    tried = [path] if path.is_absolute() else [Path(base) / path, paths.home() / path]
    for candidate in tried:
        if candidate.is_file():
            return str(candidate.resolve())
    raise ConfigError(f"config {source}: field init_checkpoint: {value}: no such file (looked for "
                      f"{', '.join(str(t) for t in dict.fromkeys(tried))})")


def load_config(source: str | Path, overrides: dict | None = None) -> TrainConfig:
    """A preset name (``smoke``, ``paper``, ``finetune``) or a YAML path, with optional nested overrides.

    A relative ``init_checkpoint`` is resolved (``resolve_init_checkpoint``): a preset's against the modbot home
    (the repository, or ``MODBOT_HOME``), a YAML file's against the file's folder, an override's against the
    working directory; it must exist."""
    from modbot import paths

    path = Path(source)
    is_preset = not path.suffix
    if is_preset:
        preset = PRESETS_DIR / f"{source}.yaml"
        if not preset.exists():
            names = ", ".join(sorted(p.stem for p in PRESETS_DIR.glob("*.yaml")))
            raise ConfigError(f"config {source!r}: no such preset ({names}) and not a .yaml path")
        path = preset
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except OSError as err:
        raise ConfigError(f"config {path}: cannot read ({err.strerror})") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(f"config {path}: malformed YAML{where}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config {path}: expected a mapping of fields, got {type(data).__name__}")
    overrides = dict(overrides or {})
    if overrides.get("init_checkpoint"):
        overrides["init_checkpoint"] = resolve_init_checkpoint(overrides["init_checkpoint"], Path.cwd(), "--set")
    elif isinstance(data.get("init_checkpoint"), str) and "init_checkpoint" not in overrides:
        base = paths.home() if is_preset else path.resolve().parent
        data = {**data, "init_checkpoint": resolve_init_checkpoint(data["init_checkpoint"], base, str(path))}
    return validate_config(_merge(data, overrides), str(path))


def validate_config(data: dict, source: str) -> TrainConfig:
    """``data`` as a :class:`TrainConfig`; a bad field raises :class:`ConfigError` naming ``source`` and the field."""
    try:
        return TrainConfig.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        field = ".".join(str(p) for p in first["loc"])
        raise ConfigError(f"config {source}: field {field}: {first['msg']} (got {first.get('input')!r})") from None


# Fields a resumed run may change: how long it goes on, how its final policy is picked and how many processes and
# threads it uses, nothing that would make the iterations already done and those still to come disagree about what
# was trained.
RESUME_OVERRIDES = ("iterations", "select_top", "select_episodes", "select_designs", "select_height_cm", "workers",
                    "torch_threads")


def resume_config(run_dir: Path, overrides: dict | None = None) -> TrainConfig:
    """The saved config of the run in ``run_dir`` with ``overrides`` (only ``RESUME_OVERRIDES``) applied."""
    saved = Path(run_dir) / "config.yaml"
    if not saved.exists():
        raise FileNotFoundError(f"--resume {run_dir}: no config.yaml there (not a run directory)")
    overrides = overrides or {}
    refused = sorted(set(overrides) - set(RESUME_OVERRIDES))
    if refused:
        raise ConfigError(f"--resume {run_dir}: field {refused[0]} cannot change in a resumed run (allowed: "
                          f"{', '.join(RESUME_OVERRIDES)}); start a new run, or fine-tune from its policy with "
                          "init_checkpoint")
    return validate_config(_merge(yaml.safe_load(saved.read_text()), overrides), str(saved))
