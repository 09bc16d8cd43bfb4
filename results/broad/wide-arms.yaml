# Further arms of the wide recipe, each paired against it on five seeds (issue point 3 allows at most six beyond the
# first comparison). Run it with
#   modbot sweep --file results/broad/wide-arms.yaml --out results/broad/sweeps/wide-arms --workers-per-trial 2
# The wide arm's trials are the first comparison's (the same recipe, seeds and protocol): they are copied from it,
# not trained again. Both further arms go at what stops every run so far, the first riser above 6-10 cm
# (docs/broad-training.md, "What limits the learner"):
# wide-horizon-24: the policy optimised through 24 imagined steps (2 s) instead of 12, so that a climb's pay-off
#   after the riser reaches the steps that start it (about 1.4x an iteration's cost);
# wide-stance-0.05: a quarter of the stance penalty (0.2 per rad² of leg joint angle from nominal), which taxes the
#   bent, loaded leg a climb takes.
config: wide
seeds: 0-4
arms:
  wide: null
  wide-horizon-24: {policy_opt: {horizon: 24}}
  wide-stance-0.05: {reward: {stance: 0.05}}
eval: {terrain_draw: episode, extra_designs: [fourleg-unseen]}
reuse: [results/broad/sweeps/wide-vs-paper]
