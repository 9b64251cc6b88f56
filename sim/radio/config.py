"""Radio configuration: frozen pydantic models composed by the scenario schema as its ``radio:`` section.

Names follow sionna-rt and carry units (``tx_power_dbm``, ``frequency_hz``, ``bandwidth_hz``,
``noise_figure_db``, ``sigma_db``, ``decorrelation_m``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

DEFAULT_REFLECTION_ORDER = 6  # chosen by agreement with Sionna RT (depth 6) and map time; see docs/architecture.md
MAX_REFLECTION_ORDER = 8


class RadioConfigError(ValueError):
    """Bad radio input (transmitter placement, frequency, material, non-finite points); the message
    names the field or value. Field-level constraints of the config models raise pydantic's
    ``ValidationError`` (also a ``ValueError``) naming the field."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _finite(name: str, v: float) -> float:
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v!r}")
    return v


class TransmitterConfig(_Model):
    """The radio source: an isotropic-pattern antenna at ``position_m``."""

    position_m: tuple[float, float, float] = Field(
        (30.0, 20.0, 1.0), description="transmitter antenna position in the world frame [m]"
    )
    tx_power_dbm: float = Field(0.0, description="transmit power at the antenna port [dBm]")
    frequency_hz: float = Field(2.4e9, gt=0, description="carrier frequency [Hz]")
    antenna_gain_dbi: float = Field(0.0, description="transmit antenna gain [dBi]")

    @field_validator("position_m")
    @classmethod
    def _finite_position(cls, v):
        if not all(math.isfinite(c) for c in v):
            raise ValueError(f"position_m must be finite, got {v}")
        return v

    @field_validator("tx_power_dbm", "antenna_gain_dbi")
    @classmethod
    def _finite_scalar(cls, v, info):
        return _finite(info.field_name, v)


class ReceiverConfig(_Model):
    """The robot's radio: antenna on the robot, noise floor kTB + NF, a sensitivity floor."""

    antenna_height_m: float = Field(0.8, gt=0, description="receiver antenna height above the floor [m]")
    antenna_gain_dbi: float = Field(0.0, description="receive antenna gain [dBi]")
    bandwidth_hz: float = Field(20e6, gt=0, description="receiver noise bandwidth [Hz]")
    noise_figure_db: float = Field(7.0, ge=0, description="receiver noise figure [dB]")
    snr_floor_db: float = Field(
        -10.0, description="sensitivity: an SNR below this is reported as this value, as a real radio does [dB]"
    )
    dropout_probability: float = Field(
        0.0, ge=0, le=1, description="probability that a sample is lost (reported as NaN), for fault tests"
    )

    @field_validator("antenna_gain_dbi", "snr_floor_db")
    @classmethod
    def _finite_scalar(cls, v, info):
        return _finite(info.field_name, v)

    @property
    def noise_floor_dbm(self) -> float:
        """Thermal noise power kTB + NF: -174 dBm/Hz + 10 log10(B) + NF [dBm]."""
        return -174.0 + 10.0 * math.log10(self.bandwidth_hz) + self.noise_figure_db


class ShadowingConfig(_Model):
    """Large-scale log-normal shadowing, spatially correlated after Gudmundson: exp(-d / decorrelation_m)."""

    enabled: bool = Field(True, description="add the shadowing field to the sensor's samples")
    sigma_db: float = Field(4.0, ge=0, description="shadowing standard deviation [dB]")
    decorrelation_m: float = Field(3.0, gt=0, description="Gudmundson decorrelation distance d_corr [m]")
    seed: int = Field(0, description="seed of the shadowing field: fixed per scenario (same place, same shadowing)")


class FadingConfig(_Model):
    """Per-sample small-scale fading or measurement noise, drawn independently for every sample."""

    kind: Literal["none", "gaussian", "rician"] = Field(
        "gaussian", description="'gaussian': N(0, sigma_db) in dB; 'rician': Rician power gain with unit mean"
    )
    sigma_db: float = Field(1.0, ge=0, description="standard deviation of the Gaussian measurement noise [dB]")
    k_factor_db: float = Field(6.0, description="Rician K factor (LoS to scattered power ratio) [dB]")


class SionnaConfig(_Model):
    """Sionna RT's radio-map solver settings (``radio.kind: sionna``; needs the ``[sionna]`` extra)."""

    max_depth: int = Field(6, ge=0, le=16, description="most interactions (reflections, refractions) per path")
    samples_per_tx: int = Field(10_000_000, ge=1000, description="rays shot from the transmitter per polarisation")
    diffraction: bool = Field(False, description="let Sionna add first-order edge diffraction")
    seed: int = Field(0, description="seed of Sionna's ray sampling")


class RadioConfig(_Model):
    """The whole radio model: source, receiver, propagation effects, shadowing, fading and the map cache."""

    kind: Literal["raytrace", "sionna", "map_file"] = Field(
        "raytrace",
        description="'raytrace': computed from the layout; 'sionna': Sionna RT's radio map of the layout (extra [sionna]); 'map_file': a surveyed SNR map read from map_file",
    )
    transmitter: TransmitterConfig = Field(default_factory=TransmitterConfig, description="the radio source")
    receiver: ReceiverConfig = Field(default_factory=ReceiverConfig, description="the robot's radio")
    sionna: SionnaConfig = Field(default_factory=SionnaConfig, description="Sionna RT settings (kind 'sionna')")
    shadowing: ShadowingConfig = Field(default_factory=ShadowingConfig, description="correlated log-normal shadowing")
    fading: FadingConfig = Field(default_factory=FadingConfig, description="per-sample fading / measurement noise")
    los: bool = Field(True, description="include the direct path")
    reflection: bool = Field(True, description="include specular reflections up to max_reflection_order")
    penetration: bool = Field(
        True, description="paths through solids pay a slab penetration loss; when false such paths are dropped"
    )
    diffraction: bool = Field(
        True, description="knife-edge diffraction (ITU-R P.526) around vertical edges of walls, pillars and cars that block the direct path"
    )
    reflected_diffraction: bool = Field(
        True, description="diffraction of paths reflected once off the floor or the ceiling (reflection-diffraction and diffraction-reflection, by image sources)"
    )
    max_reflection_order: int = Field(
        DEFAULT_REFLECTION_ORDER, ge=0, le=MAX_REFLECTION_ORDER,
        description="highest specular reflection order (0 disables reflections; 1: image method only; 2 and up add shot rays)",
    )
    bounce_rays: int = Field(
        1_000_000, ge=1000, le=50_000_000,
        description="rays shot from the transmitter for reflections of order 2 and up (more: less noise, slower)",
    )
    polarization: Literal["average", "te", "tm"] = Field(
        "average", description="Fresnel/slab polarisation: 'average' averages TE and TM powers"
    )
    penetration_cap_db: float = Field(
        80.0, gt=0, description="cap on a path's total penetration loss; a metal (perfect conductor) crossing costs the cap [dB]"
    )
    map_resolution_m: float = Field(0.25, gt=0, description="ground-truth SNR map grid spacing [m]")
    map_file: str | None = Field(
        None, description="NPZ or CSV SNR map (kind 'map_file'); see sim.radio.field.load_snr_map_file; shadowing still applies when enabled (disable it for a survey that already contains it)",
    )
    cache_dir: str | None = Field(
        None, description="ground-truth map cache; default $RADIO_SEEKER_CACHE or ~/.cache/radio-seeker"
    )

    def resolved_cache_dir(self) -> Path:
        """The cache directory: ``cache_dir``, else ``$RADIO_SEEKER_CACHE``, else ``~/.cache/radio-seeker``."""
        if self.cache_dir:
            return Path(self.cache_dir).expanduser()
        env = os.environ.get("RADIO_SEEKER_CACHE")
        if env:
            return Path(env).expanduser()
        return Path.home() / ".cache" / "radio-seeker"
