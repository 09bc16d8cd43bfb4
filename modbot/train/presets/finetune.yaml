# Fine-tune the shipped policy on one design (override `designs` and `terrains` for yours), keeping its curriculum
# short: start from the checkpoint's policy and model, collect fresh data for the new design, a few iterations.
name: finetune
designs: [wlllwl]
terrains: [stairs, curbs]
init_checkpoint: checkpoints/modbot-wide.pt
# Start at the checkpoint's curriculum level (capped at the default 12 cm top): a few iterations from flat ground
# never reach the 10 cm features (in the earlier simulator three rose to 4 cm; wlllwl at 10 cm then tied zero-shot).
init_curriculum: true
# Fresh stair and curb instances every iteration, as the wide recipe trains: the result is judged on evaluation draws.
terrain_draw: iteration
# Six iterations: a fine-tune of about 10-12 minutes on a 2-core laptop in today's simulator (each iteration ~100 s
# at 10-12 cm), inside the 20 minutes a user is asked to wait.
iterations: 6
model_steps_first: 300
policy_steps: 150
data: {initial_episodes: 8, policy_episodes: 2, noisy_episodes: 2}
curriculum: {threshold_m: 2.0}
policy_opt: {lr: 3.0e-4}
reward: {stance: 0.2}  # the shipped policy's recipe: legs held near their nominal stance
