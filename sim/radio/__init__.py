"""Ray-traced radio propagation (Friis + ITU-R P.2040 slab penetration + specular reflections with
Fresnel loss up to ``max_reflection_order``), correlated shadowing, fading, the SNR sensor and SNR maps.

Model (all paths add incoherently, in power):

- direct path: Friis loss plus, per solid crossed, the ITU-R P.2040 single-layer slab loss of its
  material at the carrier (thickness ``min(solid.thickness_m, chord * cos(theta))``, incidence angle
  of the more normal of its entry/exit faces); metal is opaque: a path's total penetration loss is
  capped at ``penetration_cap_db`` (80 dB) and a metal crossing costs the cap;
- first-order specular reflections off every box face (walls, pillars, cars, floor, ceiling) by the
  image method, Fresnel half-space loss (``polarization``: TE, TM or the average of their powers;
  metal reflects losslessly), each leg paying its own penetration;
- reflections of order 2 to ``max_reflection_order`` (default 6) by shooting and bouncing
  ``bounce_rays`` rays (``sim.radio.bounce``): Fresnel power per bounce, a split into reflected and
  transmitted ray at dielectric faces, ray-tube density on the map plane;
- diffraction (``diffraction=True``): a knife edge (ITU-R P.526 J(nu)) around the two outermost
  vertical edges of each box blocking the direct ray (rays blocked by at most 3 boxes; an edge that
  touches another solid is no edge of the merged outline and does not diffract), and over the
  tops of boxes lower than the ceiling (cars, low walls) after Deygout (main edge + one per side);
- diffraction of reflected paths (``reflected_diffraction=True``): the same knife edges from the
  Tx's image in the floor and in the ceiling (reflection-diffraction) and towards the Rx's image
  (diffraction-reflection), the leg through the plane folded back at it to pay its real
  penetration and the slab's Fresnel loss;
- shadowing: a Gudmundson-correlated Gaussian field in dB (circulant embedding), fixed per scenario
  by ``shadowing.seed``; fading per sample: Gaussian in dB or Rician power with unit mean;
- the receiver reports ``max(SNR, snr_floor_db)``, NaN on a dropout.

Maps are 2-D at the receiver antenna height above z = 0 (a robot on a ramp samples the map at its
(x, y)); nodes inside solids are NaN with ``inside_solid`` set.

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
    SionnaConfig,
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
    "SionnaConfig",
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
