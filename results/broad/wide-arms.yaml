# Further arms of the wide recipe, each paired against it on five seeds (issue point 3: at most six beyond the
# first comparison). Run it with
#   modbot sweep --file results/broad/wide-arms.yaml --out results/broad/sweeps/wide-arms --workers-per-trial 2
# wide-fixed-terrain: the terrain-draw ablation (one instance per terrain and level for the whole run, as paper);
# wide-6-per-iteration: twice the designs per iteration (twice the simulation and BPTT batch per design draw; a
# cost above the paper preset's, to see what the draw size buys); wide-60-iterations: longer training.
config: wide
seeds: 0-4
arms:
  wide: null
  wide-fixed-terrain: {terrain_draw: fixed}
  wide-6-per-iteration: {designs_per_iteration: 6}
  wide-60-iterations: {iterations: 60}
eval: {terrain_draw: episode, extra_designs: [fourleg-unseen]}
