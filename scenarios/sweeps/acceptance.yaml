# Acceptance test of the source-seeking planner: the paper's two garage scenarios with the legged
# robot, the factor-graph seeker with the hierarchical planner against the lawnmower and frontier
# baselines, five seeds each. A run stops when the robot is within the goal radius (2 m) of the
# transmitter; time to source is the metric (a run that never reaches counts as the 600 s budget).
#   seeker sweep scenarios/sweeps/acceptance.yaml --workers 2 --out runs/acceptance && seeker report runs/acceptance
name: acceptance
description: garage_a and garage_b x fg x hierarchical, lawnmower, frontier x 5 seeds, legged base, stop at the source.
scenarios: [garage_a, garage_b]
models: [fg]
planners: [hierarchical, lawnmower, frontier]
seeds: [0, 1, 2, 3, 4]
base: legged
set: [mission.stop_at_source=true]
