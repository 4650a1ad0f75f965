"""Comparison models (constant velocity, nearest neighbour, VectorNet-style), kept apart from the
paper's models in `mpbench.models`. Importing this package registers them."""

from baselines import constant_velocity, nearest_neighbour, nearest_neighbour_map  # noqa: F401
