# Fine-tune the shipped policy on one design (override `designs` and `terrains` for yours), keeping its curriculum
# short: start from the checkpoint's policy and model, collect fresh data for the new design, a few iterations.
name: finetune
designs: [wlllwl]
terrains: [stairs, curbs]
init_checkpoint: checkpoints/modbot-paper.pt
# Start at the checkpoint's curriculum level (capped at the default 12 cm top): in three iterations a curriculum
# from flat ground reaches 4 cm and never trains on the 10 cm features (wlllwl: 10 cm tied with zero-shot; from the
# checkpoint's level 1.08 against 0.92 m, docs/results.md).
init_curriculum: true
iterations: 3
model_steps_first: 300
policy_steps: 150
data: {initial_episodes: 8, policy_episodes: 2, noisy_episodes: 2}
curriculum: {threshold_m: 2.0}
policy_opt: {lr: 3.0e-4}
reward: {stance: 0.2}  # the shipped policy's recipe: legs held near their nominal stance
