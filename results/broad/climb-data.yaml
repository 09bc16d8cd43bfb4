# The next arm aimed at the climb, paired against the paper recipe on five seeds (the third beyond the first
# comparison; issue point 3 allows six). Run it with
#   modbot sweep --file results/broad/climb-data.yaml --out results/broad/sweeps/climb-data --workers-per-trial 2
# Written before it runs, from what the climb arms' models showed (docs/broad-training.md, "What limits the
# learner"): no trial's model predicts the tripod's climbs on 10 cm stairs, and one trial's model, fitted with the
# tripod's climbs at 18 % of its data, predicts about half of the climb's height gain (at 2 % it does not).
# paper-tripod-data: two of the baseline gait's episodes per design × curriculum level every iteration, beside the
#   policy's four and the four noisy plans, as model data only (never policy start states): a fifth of each
#   iteration's new episodes, about the share that made the model see climbs.
# The paper arm's trials are the first sweep's (the same recipe, seeds and protocol), copied, not trained again.
config: paper
seeds: 0-4
arms:
  paper: null
  paper-tripod-data: {data: {tripod_episodes: 2}}
eval: {terrain_draw: episode, extra_designs: [fourleg-unseen]}
reuse: [results/broad/sweeps/wide-vs-paper]
# The same rule as the earlier sweeps, applied by the report: the arm replaces `paper` when its seed-paired gain in
# the mean of the two held-out-design 10 cm rows is above zero at 95 %, and no 2 cm row of Table 1 has its paired
# interval wholly below -0.2 m. The risers passed on 10 cm stairs are reported beside it.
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
