"""Radio materials after ITU-R P.2040 (Table 3): eps' = a f^b, sigma = c f^d [S/m], f in GHz.

The layout refers to materials by name; the radio model derives penetration and reflection
losses from these parameters at the carrier frequency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

EPS0 = 8.8541878128e-12  # vacuum permittivity [F/m]


@dataclass(frozen=True)
class Material:
    """ITU-R P.2040 material; ``perfect_conductor`` materials are opaque (reflection coefficient 1)."""

    name: str
    a: float = 1.0
    b: float = 0.0
    c: float = 0.0
    d: float = 0.0
    perfect_conductor: bool = False
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)  # render colour

    def relative_permittivity(self, frequency_hz: float) -> complex:
        """Complex relative permittivity eps' - j sigma / (omega eps0) at ``frequency_hz``."""
        if not frequency_hz > 0:
            raise ValueError(f"frequency_hz must be positive, got {frequency_hz!r}")
        f_ghz = frequency_hz / 1e9
        eps_real = self.a * f_ghz**self.b
        sigma = self.c * f_ghz**self.d
        return complex(eps_real, -sigma / (2 * math.pi * frequency_hz * EPS0))


MATERIALS: dict[str, Material] = {
    m.name: m
    for m in (
        Material("concrete", 5.24, 0.0, 0.0462, 0.7822, rgba=(0.62, 0.62, 0.60, 1.0)),
        Material("brick", 3.91, 0.0, 0.0238, 0.16, rgba=(0.65, 0.35, 0.28, 1.0)),
        Material("plasterboard", 2.73, 0.0, 0.0085, 0.9395, rgba=(0.85, 0.85, 0.82, 1.0)),
        Material("drywall", 2.73, 0.0, 0.0085, 0.9395, rgba=(0.85, 0.85, 0.82, 1.0)),
        Material("wood", 1.99, 0.0, 0.0047, 1.0718, rgba=(0.55, 0.40, 0.25, 1.0)),
        Material("glass", 6.31, 0.0, 0.0036, 1.3394, rgba=(0.6, 0.8, 0.9, 0.5)),
        Material("metal", perfect_conductor=True, rgba=(0.35, 0.40, 0.50, 1.0)),
    )
}


def get_material(name: str) -> Material:
    """Look a material up by name; raises ``KeyError`` listing the known names."""
    try:
        return MATERIALS[name]
    except KeyError:
        raise KeyError(
            f"unknown material {name!r}; known materials: {', '.join(sorted(MATERIALS))}"
        ) from None
