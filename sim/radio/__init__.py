"""Ray-traced radio propagation (Friis + ITU-R P.2040 slab penetration + first-order image-method
reflections with Fresnel loss), correlated shadowing, fading, the SNR sensor and SNR maps.

Typical use::

    sensor = SnrSensor.from_layout(layout, RadioConfig(), seed=0)   # map computed once, cached
    snr_db = sensor.sample(antenna_position_m, time_s)
"""

from sim.radio.config import (
    FadingConfig,
    RadioConfig,
    RadioConfigError,
    ReceiverConfig,
    ShadowingConfig,
    TransmitterConfig,
)
from sim.radio.em import (
    free_space_path_loss_db,
    fresnel_reflection_loss_db,
    noise_floor_dbm,
    slab_transmission_loss_db,
)
from sim.radio.field import (
    SnrField,
    SnrMap,
    compute_snr_map,
    ground_truth_map,
    load_snr_map_file,
    map_cache_key,
)
from sim.radio.plot import plot_snr_map
from sim.radio.scene import RadioScene
from sim.radio.sensor import InsideSolidError, SnrSensor
from sim.radio.shadowing import shadowing_grid
from sim.radio.solver import NO_PATH_DB, Paths, PathSolver

__all__ = [
    "NO_PATH_DB",
    "FadingConfig",
    "InsideSolidError",
    "PathSolver",
    "Paths",
    "RadioConfig",
    "RadioConfigError",
    "RadioScene",
    "ReceiverConfig",
    "ShadowingConfig",
    "SnrField",
    "SnrMap",
    "SnrSensor",
    "TransmitterConfig",
    "compute_snr_map",
    "free_space_path_loss_db",
    "fresnel_reflection_loss_db",
    "ground_truth_map",
    "load_snr_map_file",
    "map_cache_key",
    "noise_floor_dbm",
    "plot_snr_map",
    "shadowing_grid",
    "slab_transmission_loss_db",
]
