# Further arms aimed at the climb, each paired against the paper recipe on five seeds (issue point 3 allows at most
# six beyond the first comparison). Run it with
#   modbot sweep --file results/broad/climb-arms.yaml --out results/broad/sweeps/climb-arms --workers-per-trial 2
# Their base is `paper`, by the rule written before the first sweep ran (docs/broad-training.md): the further arms
# build on `wide` only if the first sweep's held-out 10 cm difference wide - paper has its 95 % interval's lower end
# above -0.2 m; it came out +0.15 m [-0.23, +0.53]. The paper arm's trials are the first sweep's (the same recipe,
# seeds and protocol): they are copied from it, not trained again. Both further arms go at what stops every run, the
# first riser (docs/broad-training.md, "What limits the learner"):
# paper-horizon-24: the policy optimised through 24 imagined steps (2 s) instead of 12, so that a climb's pay-off
#   after the riser reaches the steps that start it (about 1.4x an iteration's cost);
# paper-stance-0.05: a quarter of the stance penalty (0.2 per rad² of leg joint angle from nominal), which taxes the
#   bent, loaded leg a climb takes.
config: paper
seeds: 0-4
arms:
  paper: null
  paper-horizon-24: {policy_opt: {horizon: 24}}
  paper-stance-0.05: {reward: {stance: 0.05}}
eval: {terrain_draw: episode, extra_designs: [fourleg-unseen]}
reuse: [results/broad/sweeps/wide-vs-paper]
# The rule written before the first sweep ran (docs/broad-training.md), applied by the report: an arm replaces
# `paper` when its seed-paired gain in the mean of the two held-out-design 10 cm rows is above zero at 95 %, and no
# 2 cm row of Table 1 has its paired interval wholly below -0.2 m.
decide:
  gain:
    - unseen designs, seen terrains, 10 cm
    - unseen designs, unseen terrains, 10 cm
  guard:
    - seen designs, seen terrains, 2 cm
    - unseen designs, seen terrains, 2 cm
    - seen designs, unseen terrains, 2 cm
    - unseen designs, unseen terrains, 2 cm
  guard_floor: -0.2
