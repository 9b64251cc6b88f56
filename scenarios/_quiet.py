"""Silence import-time chatter that is not ours; light on purpose (no heavy imports)."""

from __future__ import annotations

import logging
import warnings


def quiet_libraries() -> None:
    """absl's MjSpec warnings and GLFW's "no DISPLAY" warning (mujoco imports glfw when no
    MUJOCO_GL is set) say nothing a user of the command line can act on."""
    logging.getLogger("absl").setLevel(logging.ERROR)
    warnings.filterwarnings("ignore", message=".*DISPLAY.*")
    warnings.filterwarnings("ignore", module="glfw")
