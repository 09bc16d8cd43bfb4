"""``modbot ppo``: the model-free comparison. PPO (stable-baselines3) on the gymnasium environment
(:class:`modbot.sim.gym_env.ModbotEnv`) with what MBRL has: the same observation function (body roll, pitch and
angular velocity, every module's joint readings, the 21 × 21 heightmap; the training run's sensor noise, one step of
latency), the same actions (joint-velocity fractions in [-1, 1]), the same designs and terrains (one environment per
design × terrain, all in one vector env: the three training designs have the same module counts, so one MLP
serves them), the same reward terms and weights (:func:`modbot.learn.reward.total_reward` of the config, on the
simulator's states instead of the model's), the same curriculum rule (features raised by ``step_cm`` once all but
``allowed_lagging`` designs pass ``threshold_m`` on the top level; every level reached stays in the mix) and the
same episode length as the MBRL data (``data.policy_steps``).

At intervals of simulator steps the policy (deterministic, no noise, one step of latency: what
``modbot eval`` gives a policy file) is evaluated with the paper's protocol on the training designs × terrains at
each ``--height-cm`` (``--episodes`` perturbed starts, 200 steps, starts ``seed * 1000 + k`` as ``evaluate``); one row
per evaluation goes to the CSV with the simulator steps spent on training so far and the wall time. Training stops
at ``--steps`` simulator steps or ``--wall-seconds``, whichever comes first. The same command again resumes an
interrupted run from its last evaluation (``FILE.state.pt``).
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np

from modbot import files

CSV_FIELDS = ("steps", "wall_s", "curriculum_cm", "check_distance")
PPO_STATE_FORMAT = "modbot-ppo-state/1"


def make_env_class():
    """The vector env's environment class: a :class:`ModbotEnv` per feature height of one design × terrain (built
    when the curriculum first reaches it), the MBRL reward, and the curriculum's mix of heights. Built here so that
    importing this module imports neither gymnasium nor torch."""
    import gymnasium as gym
    import torch

    from modbot.learn.graph import as_batch
    from modbot.learn.reward import RewardConfig, nominal_joints, total_reward
    from modbot.sim.config import NoiseConfig
    from modbot.sim.gym_env import ModbotEnv

    class _Env(gym.Env):
        metadata = {"render_modes": []}

        def __init__(self, design: str, terrain: str, reward: dict, noise: dict, episode_steps: int,
                     step_cm: float, terrain_seed: int = 0, seed: int = 0):
            torch.set_num_threads(1)
            self.design, self.terrain, self.terrain_seed = design, terrain, terrain_seed
            self.noise = NoiseConfig(**noise)
            self.episode_steps, self.step_cm = episode_steps, step_cm
            self.reward_config = RewardConfig(**reward)
            self.graph = as_batch(design, 1)
            self.nominal = nominal_joints()
            self.envs: dict[float, ModbotEnv] = {}
            self.level = 0
            self.rng = np.random.default_rng(seed)
            first = self._env(0.0)
            self.observation_space, self.action_space = first.observation_space, first.action_space
            self.current = first

        def _env(self, height: float):
            if height not in self.envs:
                self.envs[height] = ModbotEnv(self.design, self.terrain, height, self.terrain_seed,
                                              max_steps=self.episode_steps, noise=self.noise, latency_steps=1)
            return self.envs[height]

        def set_level(self, level: int) -> None:
            self.level = int(level)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            if seed is not None:
                self.rng = np.random.default_rng(seed)
            height = float(self.rng.integers(self.level + 1)) * self.step_cm
            self.current = self._env(height)
            obs, info = self.current.reset(seed=int(self.rng.integers(2**31)))
            self._state = self.current._state.copy()
            return obs, info

        def step(self, action):
            before = self._state
            action = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
            obs, _, terminated, truncated, info = self.current.step(action)
            after = self.current._state.copy()
            g = self.graph
            with torch.no_grad():
                s = g.pack_state([torch.as_tensor(before, dtype=torch.float32)[None]])
                s2 = g.pack_state([torch.as_tensor(after, dtype=torch.float32)[None]])
                a = g.pack_action([torch.as_tensor(action, dtype=torch.float32)[None]])
                reward, _ = total_reward(g, s, s2, a, self.reward_config, self.nominal)
            self._state = after
            return obs, float(reward[0]), terminated, truncated, info

        def close(self):
            for env in self.envs.values():
                env.close()

    return _Env


class PPOController:
    """A trained PPO policy as a ``Controller``: the observation function without noise, one step of latency, the
    vector env's observation normalisation, the deterministic action."""

    def __init__(self, model, obs_rms, design, clip_obs: float = 10.0, epsilon: float = 1e-8):
        from modbot.sim.observation import ObservationFunction

        self.name = "ppo"
        self.model, self.obs_rms, self.clip, self.eps = model, obs_rms, clip_obs, epsilon
        self.observe = ObservationFunction(design, None, latency_steps=1)

    def reset(self, seed=None) -> None:
        self.observe.reset(seed)

    def act(self, state, heightmap):
        obs = self.observe(state, heightmap).astype(np.float32)
        if self.obs_rms is not None:
            obs = np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.eps), -self.clip, self.clip)
        action, _ = self.model.predict(obs.astype(np.float32), deterministic=True)
        return np.clip(np.asarray(action, dtype=float), -1.0, 1.0)


class ProtocolEvaluator:
    """The paper's protocol in this process: one simulator per design × terrain × height, kept across evaluations."""

    def __init__(self, designs: list[str], terrains: list[str], heights_cm: list[float], episodes: int, steps: int,
                 seed: int = 0):
        self.designs, self.terrains, self.heights = designs, terrains, heights_cm
        self.episodes, self.steps, self.seed = episodes, steps, seed
        self.sims: dict = {}

    def _sim(self, design: str, terrain: str, height: float):
        from modbot.design.design import Design
        from modbot.sim.simulator import Simulator
        from modbot.terrain import make_terrain

        key = (design, terrain, height)
        if key not in self.sims:
            self.sims[key] = Simulator(Design.from_string(design), make_terrain(terrain, height, self.seed))
        return self.sims[key]

    def cell(self, model, obs_rms, design: str, terrain: str, height: float, episodes: int) -> list[float]:
        from modbot.design.design import Design
        from modbot.sim.rollout import run_episode

        sim = self._sim(design, terrain, height)
        ctl = PPOController(model, obs_rms, Design.from_string(design))
        return [float(run_episode(sim, ctl, self.steps, self.seed * 1000 + k).distance) for k in range(episodes)]

    def protocol(self, model, obs_rms) -> dict[str, float]:
        """-> ``{"dist_2cm": mean over design × terrain cells, "dist_2cm_DESIGN": ..., ...}`` at every height."""
        out = {}
        for h in self.heights:
            per_design = {d: [np.mean(self.cell(model, obs_rms, d, t, h, self.episodes)) for t in self.terrains]
                          for d in self.designs}
            out[f"dist_{h:g}cm"] = float(np.mean([v for vs in per_design.values() for v in vs]))
            for d, vs in per_design.items():
                out[f"dist_{h:g}cm_{d}"] = float(np.mean(vs))
        return out

    def check(self, model, obs_rms, height: float) -> dict[str, float]:
        """The curriculum's test: per design, one start per terrain at ``height``."""
        return {d: float(np.mean([self.cell(model, obs_rms, d, t, height, 1)[0] for t in self.terrains]))
                for d in self.designs}


def _save_state(path: Path, model, venv, curriculum, rows: list[dict], train_wall: float, next_eval: int,
                settings: dict) -> None:
    """What a resumed run needs, as tensors and plain values (loaded with ``weights_only=True``, no pickles)."""
    import torch

    def rms(r) -> dict:
        return {"mean": torch.as_tensor(r.mean), "var": torch.as_tensor(r.var), "count": float(r.count)}

    state = {"format": PPO_STATE_FORMAT, "settings": settings, "num_timesteps": int(model.num_timesteps),
             "policy": model.policy.state_dict(), "optimizer": model.policy.optimizer.state_dict(),
             "obs_rms": rms(venv.obs_rms), "ret_rms": rms(venv.ret_rms), "curriculum": curriculum.state_dict(),
             "rows": rows, "train_wall_s": float(train_wall), "next_eval": int(next_eval),
             "torch_rng": torch.get_rng_state()}
    files.torch_save(state, path)


def _load_state(path: Path, settings: dict) -> dict:
    import torch

    state = torch.load(path, map_location="cpu", weights_only=True)
    if state.get("format") != PPO_STATE_FORMAT:
        raise ValueError(f"{path}: not a modbot ppo state file (format {state.get('format')!r})")
    if state["settings"] != settings:
        changed = sorted(k for k in set(settings) | set(state["settings"])
                         if settings.get(k) != state["settings"].get(k))
        raise ValueError(f"{path}: written by a run with other settings ({', '.join(changed)}); resume with the "
                         "same command, or remove the file to start over")
    return state


def train_ppo(config_name: str, out: Path, total_steps: int, wall_seconds: float | None, eval_every: int,
              heights_cm: list[float], episodes: int, n_steps: int = 256, seed: int = 0, subprocess: bool = True,
              say=print) -> list[dict]:
    """Train PPO and write ``out`` (CSV, one row per evaluation) and ``out``.json (the settings).

    After every evaluation the run's state goes to ``out``.state.pt: the policy, the optimiser, the observation and
    return normalisation, the curriculum, the step and training-time counters and the rows so far. The same command
    again resumes from there (the environments start new episodes, so a resumed run continues the same training
    but does not repeat the interrupted one's episodes bit for bit)."""
    import torch
    try:
        from stable_baselines3 import PPO
    except ImportError:
        raise ValueError('modbot ppo needs stable-baselines3: pip install -e ".[ppo]"') from None
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    from modbot.design.library import resolve_all
    from modbot.train.config import load_config
    from modbot.train.curriculum import Curriculum

    torch.set_num_threads(1)
    cfg = load_config(config_name)
    designs = [d.to_string() for d in resolve_all(cfg.designs)]
    terrains = list(cfg.terrains)
    env_class = make_env_class()
    reward, noise = cfg.reward.model_dump(), cfg.noise.model_dump()
    pairs = [(d, t) for d in designs for t in terrains]

    def factory(i: int, d: str, t: str):
        return lambda: env_class(d, t, reward, noise, cfg.data.policy_steps, cfg.curriculum.step_cm,
                                 terrain_seed=seed, seed=seed * 100 + i)

    fns = [factory(i, d, t) for i, (d, t) in enumerate(pairs)]
    venv = SubprocVecEnv(fns, start_method="forkserver") if subprocess else DummyVecEnv(fns)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=0.99)
    batch = min(256, n_steps * len(pairs))
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=batch, n_epochs=5, learning_rate=3e-4, gamma=0.99,
                gae_lambda=0.95, ent_coef=0.0, seed=seed, device="cpu", verbose=0)
    curriculum = Curriculum(cfg.curriculum, designs)
    evaluator = ProtocolEvaluator(designs, terrains, heights_cm, episodes, 200, seed=0)
    rows: list[dict] = []
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    state_path = out.with_suffix(".state.pt")
    settings = {"config": config_name, "steps": total_steps, "wall_seconds": wall_seconds, "eval_every": eval_every,
                "heights_cm": list(heights_cm), "episodes": episodes, "n_steps": n_steps, "seed": seed}
    resumed = _load_state(state_path, settings) if state_path.exists() else None
    done_wall = 0.0  # training time of the run before this process (resumed)
    next_eval = eval_every
    if resumed is not None:
        model.policy.load_state_dict(resumed["policy"])
        model.policy.optimizer.load_state_dict(resumed["optimizer"])
        for name in ("obs_rms", "ret_rms"):
            r = getattr(venv, name)
            r.mean, r.var = resumed[name]["mean"].numpy(), resumed[name]["var"].numpy()
            r.count = resumed[name]["count"]
        curriculum.load_state_dict(resumed["curriculum"])
        if curriculum.level:
            venv.env_method("set_level", curriculum.level)
        model.num_timesteps = resumed["num_timesteps"]
        rows, done_wall, next_eval = list(resumed["rows"]), resumed["train_wall_s"], resumed["next_eval"]
        torch.set_rng_state(resumed["torch_rng"])
        say(f"ppo: resuming {state_path} at {model.num_timesteps} steps, {done_wall:.0f} s of training")
    started = time.time()
    eval_seconds = [0.0]

    def training_wall() -> float:
        return done_wall + time.time() - started - eval_seconds[0]

    def evaluate(steps: int) -> None:
        t0 = time.time()
        train_wall = training_wall()
        model.policy.set_training_mode(False)
        top = curriculum.top_height(designs[0])
        checked = evaluator.check(model, venv.obs_rms, top)
        rose = curriculum.update(checked)
        if rose:
            venv.env_method("set_level", curriculum.level)
        row = {"steps": steps, "wall_s": round(train_wall, 1), "curriculum_cm": top,
               "check_distance": round(float(np.mean(list(checked.values()))), 4)}
        row.update({k: round(v, 4) for k, v in evaluator.protocol(model, venv.obs_rms).items()})
        rows.append(row)
        eval_seconds[0] += time.time() - t0
        fields = list(rows[0])
        with files.atomic_open(out, "w", newline="") as f:  # rewritten whole after each evaluation
            w = csv.DictWriter(f, fieldnames=fields)
            w.writeheader()
            w.writerows(rows)
        _save_state(state_path, model, venv, curriculum, rows, train_wall, callback.next, settings)
        shown = ", ".join(f"{h:g} cm {row[f'dist_{h:g}cm']:.2f} m" for h in heights_cm)
        say(f"ppo: {steps} steps, {train_wall:.0f} s training: {shown}; curriculum {top:g} cm"
            + (f", rises to {curriculum.top_height(designs[0]):g} cm" if rose else ""))

    class Every(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next = next_eval

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                self.next += eval_every
                evaluate(self.num_timesteps)
            if wall_seconds is not None and training_wall() >= wall_seconds:
                return False
            return self.num_timesteps < total_steps

    callback = Every()

    files.write_text(out.with_suffix(".json"), json.dumps({
        "config": config_name, "designs": designs, "terrains": terrains, "reward": reward, "noise": noise,
        "episode_steps": cfg.data.policy_steps, "curriculum": cfg.curriculum.model_dump(), "steps": total_steps,
        "wall_seconds": wall_seconds, "eval_every": eval_every, "heights_cm": heights_cm, "episodes": episodes,
        "ppo": {"n_envs": len(pairs), "n_steps": n_steps, "batch_size": batch, "n_epochs": 5, "learning_rate": 3e-4,
                "gamma": 0.99, "gae_lambda": 0.95, "policy": "MlpPolicy (64, 64)", "vec_normalize": True},
        "seed": seed}, indent=1) + "\n")
    if resumed is None:
        evaluate(0)
    try:
        left = total_steps - model.num_timesteps
        over = wall_seconds is not None and training_wall() >= wall_seconds
        if left > 0 and not over:
            model.learn(total_timesteps=left, callback=callback, progress_bar=False,
                        reset_num_timesteps=resumed is None)
        if rows[-1]["steps"] != model.num_timesteps:
            evaluate(model.num_timesteps)
    finally:
        venv.close()
    return rows


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default="paper", help="the MBRL preset whose designs, terrains, reward, noise, "
                   "curriculum and episode length PPO gets (default: paper, the shipped run's)")
    p.add_argument("--steps", type=int, default=1_300_000, help="simulator steps of training (default 1.3 M, the "
                   "shipped MBRL run's)")
    p.add_argument("--wall-seconds", type=float, default=None, help="stop after this much training time, s "
                   "(evaluations not counted)")
    p.add_argument("--eval-every", type=int, default=50_000, help="evaluate every this many simulator steps")
    p.add_argument("--height-cm", action="append", type=float, default=None,
                   help="evaluation feature heights, cm; repeatable (default 2 and 10)")
    p.add_argument("--episodes", type=int, default=2, help="evaluation starts per design × terrain (default 2)")
    p.add_argument("--n-steps", type=int, default=256, help="PPO rollout length per environment (default 256)")
    p.add_argument("--seed", type=int, default=0, help="seed of PPO and the training episodes")
    p.add_argument("--no-subprocess", action="store_true", help="run the environments in this process")
    p.add_argument("--out", required=True, metavar="FILE.csv", help="the evaluations, one row each (and FILE.json)")


def run_from_args(args: argparse.Namespace) -> int:
    for name in ("steps", "eval_every", "episodes", "n_steps"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} {getattr(args, name)}: allowed: 1 or more")
    if args.wall_seconds is not None and args.wall_seconds <= 0:
        raise ValueError(f"--wall-seconds {args.wall_seconds:g}: allowed: above 0")
    rows = train_ppo(args.config, Path(args.out), args.steps, args.wall_seconds, args.eval_every,
                     args.height_cm or [2.0, 10.0], args.episodes, n_steps=args.n_steps, seed=args.seed,
                     subprocess=not args.no_subprocess)
    print(f"wrote {args.out} ({len(rows)} evaluations)")
    return 0
