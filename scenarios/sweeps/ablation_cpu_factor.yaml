# Ablation: a robot's weaker computer. A plan takes effect after its measured wall time times
# cpu_factor: 1 (the reference: the first override set) against 10 and 50, for the factor graph
# and the full GP. Does the factor graph's speed advantage decide the outcome, as the paper argues?
# Planar, measured latency, 10 paired seeds per garage; 120 runs.
#   seeker sweep ablation_cpu_factor && seeker report runs/ablation_cpu_factor --csv docs/results/ablation_cpu_factor.csv
name: ablation_cpu_factor
description: fg, gp x garage_a, garage_b x cpu_factor in {1 (reference), 10, 50} x 10 seeds, planar, measured latency.
scenarios: [garage_a, garage_b]
models: [fg, gp]
planners: [hierarchical]
seeds: 10
base: planar
set: [seeker.planner_params.latency=measured]
overrides:
  - [seeker.planner_params.cpu_factor=1]
  - [seeker.planner_params.cpu_factor=10]
  - [seeker.planner_params.cpu_factor=50]
