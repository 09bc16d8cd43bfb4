# Broad-design training: one policy for the 54 designs of group wide (every six-module design but the
# four-leg/two-wheel family, of which only the paper's three training designs are in, and two five-leg designs;
# plus four with empty ports), on stairs and curbs, with the paper preset's networks and optimiser.
# Cost per iteration as the paper preset's: each iteration evaluates, collects on-policy data for and optimises the
# policy on three of the 54 designs (designs_per_iteration), taken in turn from a fresh permutation per pass so
# every design comes up once every 18 iterations; the model fits on every design's data with the paper's steps and
# batch. The curriculum rises for all designs together once two of an iteration's three pass (allowed_lagging 1).
# The random data before iteration 1 covers all 54 designs: 4 episodes each (216, the paper's three designs get 24
# each, 72).
# Terrain: every iteration's episodes run on fresh instances of each terrain × level (riser heights and where the
# first feature starts; terrain_draw iteration), from the training block of seeds; the final selection re-runs the
# 8 front-runners on 6 of the wide designs (drawn once from the seed), 5 episodes each, on selection draws: the
# paper's 960 selection episodes. No design outside group wide, and no evaluation draw, enters training, the
# iteration checks or the selection (fourleg-unseen, where zero-shot transfer is measured, stays out).
name: wide
seed: 2
designs: [wide]
designs_per_iteration: 3
terrain_draw: iteration
terrains: [stairs, curbs]
torch_threads: 2
iterations: 40
model_steps_first: 1000
policy_steps: 60
data: {initial_episodes: 4, initial_steps: 100, policy_episodes: 4, noisy_episodes: 4, policy_steps: 100,
       action_noise: 0.3, start_states_per_design: 512, start_yaw_spread: 0.35}
curriculum: {step_cm: 2.0, max_cm: 14.0, threshold_m: 2.0, allowed_lagging: 1}
model: {steps: 300, batch_size: 512, eval_every: 100, mirror_data: true, seed: 2}
dynamics: {gnn: {hidden: 64, update: mlp}}
policy: {gnn: {hidden: 32, update: gru}, mirror: true}
policy_opt: {batch_size: 192, horizon: 12, lr: 3.0e-3, validate_every: 20, validation_multiplier: 4,
             validation_tolerance: 0.02, entropy_coef: 1.0e-3, seed: 2}
eval_episodes: 4
eval_steps: 200
reward: {stance: 0.2}
select_top: 8
select_episodes: 5
select_design_draw: 6
select_height_cm: [2.0, 10.0]
