# Table 2 at a size a 2-core CPU runs in about 40 minutes for all four conditions on three seeds (12 trainings per
# seed, two at a time): the paper preset's recipe (mirror-equivariant policy, mirrored model data, stance weight,
# turned start states) with fewer and shorter iterations, smaller batches and fewer episodes. The designs and
# terrains come from each Table 2 condition (`modbot table2`); allowed_lagging is 0 so that a one-design trial runs
# the same curriculum rule as a three-design one. Much less training than the paper preset (40 iterations): the
# table compares the four conditions with each other at equal training, it does not reach Table 1's distances.
name: table2
designs: [train]
terrains: [stairs, curbs]
torch_threads: 1
iterations: 4
model_steps_first: 300
policy_steps: 30
data: {initial_episodes: 8, initial_steps: 100, policy_episodes: 2, noisy_episodes: 2, policy_steps: 100,
       action_noise: 0.3, start_states_per_design: 128, start_yaw_spread: 0.35}
curriculum: {step_cm: 2.0, max_cm: 14.0, threshold_m: 1.5, allowed_lagging: 0}
model: {steps: 120, batch_size: 256, eval_every: 60, mirror_data: true}
dynamics: {gnn: {hidden: 64, update: mlp}}
policy: {gnn: {hidden: 32, update: gru}, mirror: true}
policy_opt: {batch_size: 96, horizon: 12, lr: 3.0e-3, validate_every: 15, validation_multiplier: 4,
             validation_tolerance: 0.02, entropy_coef: 1.0e-3}
eval_episodes: 2
eval_steps: 150
reward: {stance: 0.2}
