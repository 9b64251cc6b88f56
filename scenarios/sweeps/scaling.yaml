# The paper's scaling study: inference time against the number of measurements. One long mission
# per model in the four-bay garage (2400 s at 10 Hz SNR: about 24,000 measurements), planar base.
# Per-step model and planner times are in each run's metrics.parquet (model_time_s,
# planner_time_s, n_measurements). `seeker bench inference` measures the same on synthetic data.
name: scaling
description: garage_large x fg, gp, gp_limited, one 2400 s mission each (inference time vs measurements).
scenarios: [garage_large]
models: [fg, gp, gp_limited]
planners: [hierarchical]
seeds: [0]
base: planar
