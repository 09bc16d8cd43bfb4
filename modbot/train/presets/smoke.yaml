# Seconds-scale end-to-end check of the whole loop: tiny networks, one design, flat ground first.
name: smoke
designs: [lwllwl]
terrains: [stairs]
iterations: 2
model_steps_first: 150
policy_steps: 20
data: {initial_episodes: 4, initial_steps: 40, policy_episodes: 1, noisy_episodes: 1, policy_steps: 40,
       start_states_per_design: 64}
curriculum: {threshold_m: 0.5}
model: {steps: 60, batch_size: 64, eval_every: 50}
dynamics: {gnn: {hidden: 32, update: mlp}}
policy: {gnn: {hidden: 32, update: gru}}
policy_opt: {batch_size: 32, horizon: 8, validate_every: 10, validation_multiplier: 2}
eval_episodes: 1
eval_steps: 40
