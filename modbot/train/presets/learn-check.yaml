# The CI learning check: one design with wheels on flat ground, tiny networks, three iterations of the full loop.
# A broken learner ends near 0 m; a working one drives forward (see tests/test_learning.py).
name: learn-check
designs: [lwllwl]
terrains: [flat]
iterations: 3
model_steps_first: 400
policy_steps: 60
# Its episodes are short (60 and 100 steps), so start states keep the heading they had (face_forward off).
data: {initial_episodes: 24, initial_steps: 100, policy_episodes: 4, noisy_episodes: 4,
       policy_steps: 60, start_states_per_design: 128, face_forward: false}
model: {steps: 200, batch_size: 256, eval_every: 100}
dynamics: {gnn: {hidden: 32, update: mlp}}
policy: {gnn: {hidden: 32, update: gru}}
policy_opt: {batch_size: 64, horizon: 12, lr: 3.0e-3, validate_every: 20, validation_multiplier: 4,
             validation_tolerance: 0.02}
reward: {effort: 0.001}
eval_episodes: 2
eval_steps: 100
