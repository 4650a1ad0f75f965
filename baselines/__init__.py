"""Comparison models (constant velocity, nearest neighbour, VectorNet-style), kept apart from the
paper's models in `mpbench.models`."""
