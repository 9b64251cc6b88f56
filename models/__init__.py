"""MJCF assets shipped with the package."""

from __future__ import annotations

import pathlib

SPOT_XML: pathlib.Path = pathlib.Path(__file__).resolve().parent / "spot.xml"

__all__ = ["SPOT_XML"]
