# Ablation: where the local graph puts its weak prior. Only on values no link joins to the data
# (the paper's Algorithm 2, the default, the reference: the first override set) against a weak
# prior on every cell, which pulls unmeasured cells (unknown space, beyond walls) to prior_mean.
# Factor graph, planar, 10 paired seeds per garage; 40 runs.
#   seeker sweep ablation_local_prior && seeker report runs/ablation_local_prior --csv docs/results/ablation_local_prior.csv
name: ablation_local_prior
description: fg x garage_a, garage_b x local_prior in {unanchored (reference), every_cell} x 10 seeds, planar.
scenarios: [garage_a, garage_b]
models: [fg]
planners: [hierarchical]
seeds: 10
base: planar
overrides:
  - [seeker.model_params.local_prior=unanchored]
  - [seeker.model_params.local_prior=every_cell]
