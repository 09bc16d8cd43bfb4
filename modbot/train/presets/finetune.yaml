# Fine-tune the shipped policy on one design (override `designs` and `terrains` for yours): the policy imitates
# the baseline gait tuned to the design (modbot.train.imitation), because fine-tunes through the learned model
# left it stopped at the first 10 cm riser (docs/results.md, "Fine-tuning a new design").
name: finetune
designs: [wlllwl]
terrains: [stairs, curbs]
init_checkpoint: checkpoints/modbot-wide.pt
# Each iteration's demonstrations and checks on fresh instances of every terrain, none an evaluation draws.
terrain_draw: iteration
# Before iteration 1 the search over the default 28 gaits (the baseline, lift x cycle x stance depth, and the
# sighted baseline, which places its feet on the heightmap's ground); then per iteration demonstrations and
# cloning. 5-7.5 minutes for one design on stairs on a 2-core laptop (docs/results.md), inside the 20 a user is
# asked to wait.
iterations: 4
# The gaits steer by the heading, so the policy that imitates them observes it too: the shipped policy is widened
# with zero weights on the heading inputs (ModularPolicy.observing_heading) and starts as the shipped function.
policy: {observe_heading: true}
imitation:
  enabled: true
  search_height_cm: 10.0
  heights_cm: [2.0, 4.0, 6.0, 8.0, 10.0, 12.0]
  episodes: 8
  clone: {steps: 150}
# The kept policy: the best of the last three iterations on selection draws at Table 1's two heights.
select_top: 3
select_height_cm: [2.0, 10.0]
select_episodes: 6
