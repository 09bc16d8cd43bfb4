"""The full, typed description of a training run. Every run dumps it (with seed and package version) so that
it can be reproduced exactly; YAML presets in ``modbot/train/presets/`` are partial overrides of these defaults.
"""

from __future__ import annotations

import typing
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, NonNegativeFloat, ValidationError, field_validator, model_validator

from modbot import files
from modbot.learn import DynamicsConfig, ModelTrainConfig, PolicyConfig, PolicyOptConfig, RewardConfig
from modbot.learn.imitation import CloneConfig
from modbot.retired import RetiringModel
from modbot.sim.config import NoiseConfig, SimConfig

PRESETS_DIR = Path(__file__).parent / "presets"


class ConfigError(ValueError):
    """A config file or field that cannot be used; the message names the field and what is allowed."""


class DataConfig(RetiringModel):
    model_config = ConfigDict(extra="forbid")
    RETIRED = {"tripod_start_states": False, "top_level_share": 0.0}
    SECTION = "data."

    initial_episodes: int = Field(16, ge=1, description="random spline episodes per design before iteration 1: the "
                                                        "first model's data")
    initial_steps: int = Field(100, ge=2, description="control steps of each random episode (the paper: 100)")
    spline_scale: float = Field(0.6, gt=0, description="std of the spline knots, fraction of max joint speed "
                                "(large values tumble the robot within a few steps)")
    policy_episodes: int = Field(4, ge=0, description="deterministic policy episodes per design × terrain level: data "
                                                      "where the policy goes, which corrects the model there")
    noisy_episodes: int = Field(4, ge=0, description="model-planned + correlated-noise episodes per design × level: "
                                                     "explores around what the policy intends (Algorithm 1's second "
                                                     "kind of on-policy data)")
    tripod_episodes: int = Field(0, ge=0, description="episodes of the baseline gait (``--controller tripod``) per "
                                 "design × level each iteration, as model data only (never policy start states): "
                                 "the model sees the climbs the policy does not make yet, without which it "
                                 "predicts none (docs/broad-training.md, what limits the learner)")
    policy_steps: int = Field(100, ge=2, description="control steps of each on-policy episode (the length of the "
                                                     "initial random ones, as in the paper)")
    action_noise: float = Field(0.3, ge=0,
                                description="std of the correlated noise on planned actions (fraction of max speed): "
                                            "how far the noisy episodes explore")
    start_states_per_design: int = Field(256, ge=1,
                                         description="simulated start states kept per design for policy optimisation, "
                                                     "newest first: starts where the current policy goes")
    face_forward: bool = Field(True, description="turn start states to heading 0 (the policy does not observe "
                               "heading: starts facing every way would cancel the forward reward's gradient)")
    max_transitions: int | None = Field(1_500_000, ge=1, description="the most simulated transitions a run keeps "
                                        "as model data, over all designs; past it the oldest chunks are dropped "
                                        "from memory and deleted from data/ (a transition takes about 2.1 KB, "
                                        "the paper preset gathers 1.3 million in 40 iterations: 2.7 GB; None: "
                                        "no limit)")
    start_yaw_spread: float = Field(0.0, ge=0, le=1.5, description="turn each start state (after face_forward) by "
                                    "a fresh uniform angle in ± this each iteration, rad: on features the heightmap "
                                    "shows the turn, and the forward and yaw rewards pay for steering back (the "
                                    "held-out designs, all left-right asymmetric, pull to one side; paper: 0.35)")


class CurriculumConfig(RetiringModel):
    model_config = ConfigDict(extra="forbid")
    RETIRED = {"per_design": False, "start_cm": 0.0}
    SECTION = "curriculum."

    step_cm: float = Field(2.0, gt=0, description="feature height added per level, cm (the paper: 2)")
    max_cm: float = Field(12.0, ge=0, description="highest level, cm (the paper preset: 14, above Table 1's 10 cm)")
    threshold_m: float = Field(2.0, ge=0, description="mean eval distance (top level, all terrains) a design must "
                                                      "reach to go up a level, m: a level counts as mastered once the "
                                                      "designs walk this far on it")
    allowed_lagging: int = Field(0, ge=0, description="designs that may stay below the threshold while all still "
                                 "go up together (0: every one must pass, the paper's text), so one design that "
                                 "lags cannot hold the others on a level (paper preset: 1)")


def _gait_grid() -> list[str]:
    """The baseline with its foot lift, gait cycle and stance depth varied: 0.08-0.12 m lift (the baseline's 0.06
    stops its feet at a 10 cm riser), 0.8-1.4 s cycles, feet pressed 0 or 2 cm lower in stance; then the sighted
    baseline (feet placed on the heightmap's ground, so a lower lift clears a riser) at 0.04-0.08 m lift and the
    same cycles: 28 candidates (docs/results.md, "Fine-tuning a new design")."""
    blind = [f"tripod:lift={lift},period={period},stance_depth={depth}"
             for lift in (0.08, 0.10, 0.12) for period in (0.8, 1.0, 1.4) for depth in (0.0, 0.02)]
    sighted = [f"tripod:sighted=true,lift={lift},period={period}"
               for lift in (0.04, 0.06, 0.08) for period in (0.8, 1.0, 1.4)]
    return ["tripod", *blind, *sighted]


class ImitationConfig(RetiringModel):
    """Fine-tuning by imitation (``modbot.train.imitation``): each iteration clones a gait tuned to the designs
    instead of an MBRL step."""

    model_config = ConfigDict(extra="forbid")
    SECTION = "imitation."

    enabled: bool = Field(False, description="iterations imitate the best of ``gaits`` (searched once, before "
                          "iteration 1) instead of model → policy → data; the policy keeps its networks and "
                          "heightmap, and a design it learns this way is driven by the policy alone")
    gaits: list[str] = Field(default_factory=_gait_grid, min_length=1, description="candidate demonstrators, "
                             "controller specs of the baseline (``tripod`` or ``tripod:FIELD=VALUE,...``)")
    search_height_cm: NonNegativeFloat = Field(10.0, description="feature height the candidates are compared on, "
                                               "cm: the mean distance over the designs and training terrains there")
    search_episodes: int = Field(6, ge=1, description="episodes per candidate × design × terrain in the search, "
                                 "each on its own training draw")
    heights_cm: list[NonNegativeFloat] = Field(default_factory=lambda: [2.0, 4.0, 6.0, 8.0, 10.0, 12.0],
                                               min_length=1, description="feature heights of the demonstrations, "
                                               "cm: every one each iteration (no curriculum: the gait already "
                                               "walks them)")
    episodes: int = Field(8, ge=1, description="demonstrations per design × terrain × height each iteration, each "
                          "on its own training draw")
    noise: list[NonNegativeFloat] = Field(default_factory=lambda: [0.0, 0.1, 0.2, 0.3], min_length=1,
                                          description="std of the noise on the gait's executed commands, fraction "
                                          "of max joint speed, episode k taking entry k mod len: the policy sees "
                                          "the gait recover from where it did not mean to go")
    steps: int = Field(200, ge=2, description="control steps of each demonstration (Table 1's episode length)")
    clone: CloneConfig = Field(default_factory=CloneConfig)


class TrainConfig(RetiringModel):
    model_config = ConfigDict(extra="forbid")
    RETIRED = {"ensemble_size": 1, "ensemble_draw": "random", "policy_noise_per_iteration": False,
               "design_balance_m": None, "restart_margin_m": None, "select_designs": []}

    name: str = Field("run", description="run name, used for the run directory and checkpoint names")
    seed: int = Field(0, description="seed of the initial weights, the terrains, the simulated episodes' starts and "
                      "noise, and the buffer's draws (model.seed and policy_opt.seed seed the model fit and the policy "
                      "optimiser; `modbot train --seed N` sets all three)")
    designs: list[str] = Field(default_factory=lambda: ["wllllw", "lwllwl", "llwwll"],
                               description="training designs: names, groups or port strings (the paper's three: group "
                                           "train)")
    terrains: list[str] = Field(default_factory=lambda: ["stairs", "curbs"], description="training terrain specs (the "
                                                                                         "paper's: stairs and curbs; "
                                                                                         "staggered is held out for "
                                                                                         "Table 1)")
    designs_per_iteration: int | None = Field(
        None, ge=1, description="broad training: each iteration simulates (evaluation, on-policy data) and optimises "
        "the policy on this many of the training designs, taken in turn from a fresh permutation of all of them per "
        "pass, so a group of 54 costs per iteration what three do; the model fits on every design's data and the "
        "curriculum rises for all designs together when the iteration's draw passes (None: every design every "
        "iteration, the paper's)")
    terrain_draw: Literal["fixed", "iteration"] = Field(
        "fixed", description="fixed: one instance of each terrain × level for the whole run, laid out by the run "
        "seed (the paper preset); iteration: each iteration's episodes run on fresh instances (riser heights and "
        "where the features start) drawn from the training block of modbot.terrain.draws, and the final selection "
        "on draws of its own block, so the policy never meets one stair only and no evaluation draw is ever trained "
        "or selected on (the wide preset)")
    iterations: int = Field(10, ge=1, description="MBRL iterations (model → policy → data): the shipped run climbed to "
                                                  "the 14 cm ceiling by iteration 21 and gained most of its Table 1 "
                                                  "distance in the last ten of 40")
    workers: int | None = Field(None, ge=1, description="simulation worker processes (default: one per core): "
                                                        "simulation is the phase that spreads over cores")
    torch_threads: int = Field(1, ge=1, description="torch threads in the trainer (1 while simulation runs beside; "
                                                    "phases never overlap, so the paper preset uses both cores)")
    init_checkpoint: str | None = Field(None, description="start from this policy/model checkpoint: fine-tuning a new "
                                                          "design (preset finetune)")
    init_curriculum: bool = Field(False, description="with init_checkpoint: start every design at the curriculum "
                                  "level the checkpoint reached (capped at curriculum.max_cm) instead of flat ground, "
                                  "so that a short fine-tune trains on the features the checkpoint already walks")
    model_steps_first: int = Field(1000, ge=0, description="model gradient steps in iteration 1, where the model "
                                                           "starts from scratch (later fits go on from the last model: "
                                                           "model.steps)")
    policy_steps: int = Field(200, ge=1, description="policy optimisation steps per iteration: BPTT steps are dear, "
                                                     "and short iterations bring fresh on-policy data to correct the "
                                                     "model sooner")
    sim: SimConfig = Field(default_factory=SimConfig)
    noise: NoiseConfig = Field(default_factory=NoiseConfig, description="sensor noise in simulated policy runs: the "
                                                                        "data and evaluations see what real sensors "
                                                                        "would give")
    data: DataConfig = Field(default_factory=DataConfig)
    curriculum: CurriculumConfig = Field(default_factory=CurriculumConfig)
    model: ModelTrainConfig = Field(default_factory=ModelTrainConfig)
    dynamics: DynamicsConfig = Field(default_factory=DynamicsConfig)
    policy: PolicyConfig = Field(default_factory=PolicyConfig)
    policy_opt: PolicyOptConfig = Field(default_factory=PolicyOptConfig)
    reward: RewardConfig = Field(default_factory=RewardConfig)
    imitation: ImitationConfig = Field(default_factory=ImitationConfig)
    eval_episodes: int = Field(4, ge=1, description="deterministic episodes per design × terrain at the top level "
                               "each iteration (curriculum test, logged distance, and on-policy data)")
    eval_steps: int = Field(200, ge=1, description="control steps of each evaluation episode (200, as in Table 1's "
                                                   "protocol)")
    select_top: int = Field(0, ge=0, description="at the end, re-evaluate the policies of this many best iterations "
                                                 "(select_episodes each, same starts for all) and keep the winner as "
                                                 "policy-best.pt: one iteration's eval is too few episodes to rank "
                                                 "policies by (0: keep the best single eval); above 0, every "
                                                 "iteration's policy is kept in policies/")
    select_episodes: int = Field(10, ge=1, description="episodes per design × terrain of that final re-evaluation (the "
                                                       "same starts for every candidate)")
    select_design_draw: int | None = Field(
        None, ge=1, description="the final re-evaluation runs on this many of the training designs, drawn once from "
        "the run seed (None: all of them; the wide preset's 54 would cost 18 times the paper's three)")
    select_height_cm: NonNegativeFloat | list[NonNegativeFloat] | None = Field(
        None, description="feature height(s) of that re-evaluation, cm; with several, the winner has the best mean "
                          "over all (None: the final curriculum level; Table 1 is at 2 and 10)")

    @model_validator(mode="after")
    def _draw_fits_curriculum(self) -> TrainConfig:
        k = self.designs_per_iteration
        if k is not None and self.curriculum.allowed_lagging >= k:
            raise ValueError(f"curriculum.allowed_lagging ({self.curriculum.allowed_lagging}) must be below "
                             f"designs_per_iteration ({k}): otherwise the levels rise with no design passing")
        return self

    @field_validator("terrains")
    @classmethod
    def _terrains_exist(cls, names: list[str]) -> list[str]:
        """Every terrain loads now, not when the curriculum first rises to it hours into the run."""
        from modbot.terrain import TerrainError, load_terrain_spec

        for name in names:
            try:
                load_terrain_spec(name)
            except TerrainError as err:
                raise ValueError(str(err)) from None
        return names

    def dump(self, path: Path) -> None:
        files.write_text(path, yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False))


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
    data = read_yaml(path)
    overrides = dict(overrides or {})
    if overrides.get("init_checkpoint"):
        overrides["init_checkpoint"] = resolve_init_checkpoint(overrides["init_checkpoint"], Path.cwd(), "--set")
    elif isinstance(data.get("init_checkpoint"), str) and "init_checkpoint" not in overrides:
        base = paths.home() if is_preset else path.resolve().parent
        data = {**data, "init_checkpoint": resolve_init_checkpoint(data["init_checkpoint"], base, str(path))}
    return validate_config(_merge(data, overrides), str(path))


def read_yaml(path: Path, what: str = "config") -> dict:
    """A YAML mapping of fields (``what`` names the file in errors); unreadable, malformed or not a mapping raises
    ``ConfigError``."""
    try:
        data = yaml.safe_load(files.read_text(path)) or {}
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{what} {path}: cannot read ({getattr(err, 'strerror', None) or err})") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(f"{what} {path}: malformed YAML{where}") from None
    except RecursionError:
        raise ConfigError(f"{what} {path}: YAML nested too deeply") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{what} {path}: expected a mapping of fields, got {type(data).__name__}")
    return data


def _bool_for_number(data: dict, model: type[BaseModel], prefix: str = "") -> str | None:
    """The first field given ``true``/``false`` where the config wants a number: YAML's booleans are ints to
    pydantic (``iterations: true`` would read as 1), and no number field of a config means a yes/no."""
    for key, value in data.items():
        field = model.model_fields.get(key) if isinstance(key, str) else None
        if field is None:
            continue
        kinds = [field.annotation, *typing.get_args(field.annotation)]
        nested = next((k for k in kinds if isinstance(k, type) and issubclass(k, BaseModel)), None)
        if nested is not None and isinstance(value, dict):
            found = _bool_for_number(value, nested, f"{prefix}{key}.")
            if found:
                return found
        elif isinstance(value, bool) and bool not in kinds and any(k in (int, float) for k in kinds):
            return f"{prefix}{key}"
        elif isinstance(value, list) and bool not in kinds:
            items = [a for k in kinds for a in typing.get_args(k)]
            if any(a in (int, float) for a in items) and bool not in items and any(isinstance(v, bool) for v in value):
                return f"{prefix}{key}"
    return None


def config_with_overrides(data: dict, overrides: dict, source: str) -> TrainConfig:
    """A config's fields (a resolved config, e.g. a sweep's base) with nested ``overrides`` merged in, checked."""
    return validate_config(_merge(data, overrides), source)


def validate_config(data: dict, source: str) -> TrainConfig:
    """``data`` as a :class:`TrainConfig`; a bad field raises :class:`ConfigError` naming ``source`` and the field."""
    flagged = _bool_for_number(data, TrainConfig)
    if flagged:
        raise ConfigError(f"config {source}: field {flagged}: a number is needed, got a yes/no value "
                          f"({_lookup(data, flagged)!r})")
    try:
        return TrainConfig.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        field = ".".join(str(p) for p in first["loc"])
        if first["type"] == "value_error":  # a validator's own message names the field and what is allowed
            where = f" in {field}" if field else ""
            raise ConfigError(f"config {source}{where}: {first['msg'].removeprefix('Value error, ')}") from None
        got = repr(first.get("input"))
        got = got if len(got) <= 80 else got[:77] + "..."
        raise ConfigError(f"config {source}: field {field}: {first['msg']} (got {got})") from None


def _lookup(data: dict, dotted: str) -> object:
    for key in dotted.split("."):
        data = data[key]
    return data


# Fields a resumed run may change: how long it goes on, how its final policy is picked and how many processes and
# threads it uses, nothing that would make the iterations already done and those still to come disagree about what
# was trained.
RESUME_OVERRIDES = ("iterations", "select_top", "select_episodes", "select_height_cm", "workers", "torch_threads")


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
    data = read_yaml(saved)
    missing = [k for k in _saved_fields(Path(run_dir)) if k not in data]
    if missing:  # a torn or hand-cut file: defaults would silently stand in for what the run was trained with
        raise ConfigError(f"--resume {run_dir}: config.yaml lacks field(s) {', '.join(missing)} that the run "
                          "was started with (a damaged file?); restore it from the run's own record")
    return validate_config(_merge(data, overrides), str(saved))


def _saved_fields(run_dir: Path) -> list[str]:
    """The config fields the run state recorded (none for run states written before it recorded them)."""
    import torch

    try:
        state = torch.load(run_dir / "run-state.pt", map_location="cpu", weights_only=True)
    except Exception:  # a missing or damaged run state is reported when the trainer loads it
        return []
    config = state.get("config") if isinstance(state, dict) else None
    return list(config) if isinstance(config, dict) else []
