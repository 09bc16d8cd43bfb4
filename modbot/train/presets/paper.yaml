# The shipped checkpoint: the paper's three training designs (four legs, two symmetric wheels) on stairs and
# curbs, trained from scratch in at most 2.5 hours on a 2-core CPU (1.53 h of training and selection for the shipped
# run; the paper: 20 iterations, 8.5 h on a GPU).
# Small networks and many short iterations: simulated data is cheap here (~700 steps/s on 2 cores), BPTT steps
# are dear, and each fresh batch of on-policy data corrects the model where the policy goes. The policy and
# optimiser settings are those the CI learning check (preset learn-check) verifies, at three times its batch.
# Phases never overlap with simulation, so the trainer uses both cores.
# The stance weight holds the legs near their nominal angles (a tripod gait pays 0.003 per step for it, a robot
# sledging on folded legs 0.15): without it the policy folds its legs to their stops and stalls at 2 cm edges.
# The policy is left-right equivariant and the model sees every trajectory mirrored too (all three training designs
# are symmetric), so a straight course is the default. The 8 front-runners (highest curriculum level first) are re-run
# on 2 cm and on 10 cm features, Table 1's heights, and the best mean becomes policy-best.pt (a winner picked on 2 cm
# alone climbed 10 cm risers 40 % less far and kept its heading worse on the held-out designs).
# Each start state of policy optimisation is turned up to 0.35 rad off +x, so the policy learns to steer back (the
# held-out designs, all left-right asymmetric, pull to one side).
# The curriculum rises once two of the three designs pass (allowed_lagging 1): with all three, lwllwl held every
# design at 4-6 cm for 20-24 iterations on three seeds of five; over five paired seeds the option's Table 1 mean was
# higher on four (+0.41 m on average). 40 iterations: the shipped run (seed 2) reached the 14 cm ceiling after
# iteration 21 and its Table 1 mean went from 3.71 m at 30 iterations to 5.04 m at 40.
# That run began on the simulator before its reset was changed; this preset from scratch on today's simulator,
# which repeats bit for bit, gave a Table 1 mean of 4.34 m: the shipped file is a good draw.
name: paper
seed: 2
designs: [train]
terrains: [stairs, curbs]
torch_threads: 2
iterations: 40
model_steps_first: 1000
policy_steps: 60
data: {initial_episodes: 24, initial_steps: 100, policy_episodes: 4, noisy_episodes: 4, policy_steps: 100,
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
select_height_cm: [2.0, 10.0]
