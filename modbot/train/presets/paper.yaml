# The shipped checkpoint: the paper's three training designs (four legs, two symmetric wheels) on stairs and
# curbs, trained from scratch in at most 2.5 hours on a 2-core CPU (the paper: 20 iterations, 8.5 h on a GPU).
# Sized from bench/results/learn.json: a batch-256, T-20 policy step is ~1.9 s on one thread (1.35-1.6x faster on
# two; phases never overlap with simulation, so the trainer may use both cores), ~8 min per iteration.
name: paper
designs: [train]
terrains: [stairs, curbs]
torch_threads: 2
iterations: 16
model_steps_first: 1500
policy_steps: 300
data: {initial_episodes: 16, initial_steps: 100, policy_episodes: 2, noisy_episodes: 2, policy_steps: 100,
       action_noise: 0.3, start_states_per_design: 512}
curriculum: {step_cm: 2.0, max_cm: 14.0, threshold_m: 2.5}
model: {steps: 400, batch_size: 512, eval_every: 100}
policy_opt: {batch_size: 256, horizon: 20, validate_every: 25, entropy_coef: 1.0e-3}
eval_episodes: 2
eval_steps: 200
