# The paper's simulation experiment (its "simulation results" figure): the garage with the
# transmitter at location A and at location B, the factor graph against the two GP baselines,
# five trials each (the paper ran three), the legged robot. 30 runs of 600 s sim time.
#   seeker sweep scenarios/sweeps/paper_sim.yaml --out runs/paper_sim && seeker report runs/paper_sim
name: paper_sim
description: garage_a and garage_b x fg, gp, gp_limited x 5 seeds, legged base (the paper's simulation experiment).
scenarios: [garage_a, garage_b]
models: [fg, gp, gp_limited]
planners: [hierarchical]
seeds: [0, 1, 2, 3, 4]
base: legged
