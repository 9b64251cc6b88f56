"""The Spot-like walker: configuration, MJCF (composer entities), named getters, controllers,
trot gait and self-righting."""
