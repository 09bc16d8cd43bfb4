# The wide preset against the paper preset, five paired seeds (issue point 3's first comparison). Run it with
#   modbot sweep --file results/broad/wide-vs-paper.yaml --out results/broad/sweeps/wide-vs-paper --workers-per-trial 2
# The wide arm is preset wide written as overrides of the paper preset (tests/test_broad_training.py checks that
# they are the same config). Every trial is judged on terrain draws of the evaluation block (each episode its own),
# which no training, validation or selection draws from, with the tripod re-measured on the same draws; beside
# Table 1's rows each trial reports the fourleg-unseen group's rows and breadth (the share of its twelve designs
# where the policy goes at least as far as the tripod, per terrain and height).
config: paper
seeds: 0-4
arms:
  paper: null
  wide: {designs: [wide], designs_per_iteration: 3, terrain_draw: iteration, data: {initial_episodes: 4},
         select_episodes: 5, select_design_draw: 6}
eval: {terrain_draw: episode, extra_designs: [fourleg-unseen]}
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
