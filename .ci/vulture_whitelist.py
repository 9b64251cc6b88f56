"""Names vulture cannot see used: framework hooks and attributes read by the libraries that own
them, and the fields of data written to disk. Listed by name so a new dead name still shows.
Run: ``vulture`` (paths and options in pyproject.toml's [tool.vulture])."""

# ruff: noqa: B018, F821 - bare names are how a vulture whitelist marks them used

# Module __getattr__ (PEP 562): scenarios' lazy public API.
__getattr__

# pytest reads a module's marks from this name.
pytestmark

# reprlib.Repr limits, read by Repr.repr (scenarios.loader's bounded error values).
_.maxstring
_.maxother
_.maxlist
_.maxtuple
_.maxdict
_.maxlevel

# numpy array flags.
_.writeable

# gtsam.ISAM2Params settings, read by ISAM2.
_.enableRelinearization
_.evaluateNonlinearError

# trimesh visuals, read by the exporters.
_.face_colors

# MuJoCo MJCF / mjvCamera fields, read by the compiler and the renderer.
_.zfar
_.conaffinity
_.trackbodyid
_.azimuth
_.elevation
_.fixedcamid

# Sionna RT scene settings, read by its solvers.
_.frequency
_.rx_array
_.tx_array

# dm_control composer hooks and Environment internals, called by composer.
_._build
_.task_observables
_.after_compile
_.initialize_episode
_.before_step
_.physics_timestep
_.after_step
_.get_reward
_.get_discount
_._recompile_physics
_._make_observation_updater
_.suppress_physics_errors  # dm_control Physics API, called by composer's observation updater
_.legacy_step
_._reset_next_step
_.array_spec

# summary.json fields (scenarios.summary.RunSummary): written for the reader, not read back here.
_.final_distance_m
_.model_stats
_.end_reason
_.wall_time_s
_.loop_wall_time_s
_.real_time_factor
_.recoveries
_.env_status
_.env_stats
