"""A user module wrapped as a TorchPredictor, so `count_macs` can count it like a registry model."""

from __future__ import annotations

from dataclasses import dataclass

from torch import nn


@dataclass
class Wrapped:
    """A TorchPredictor around `net`, whose example inputs are always `inputs`."""

    net: nn.Module
    inputs: tuple
    name: str = "user_module"
    modes: int = 1

    @property
    def module(self) -> nn.Module:
        return self.net

    def example_inputs(self, n_agents: int) -> tuple:
        return self.inputs

    def predict(self, scenes, maps=None):
        raise NotImplementedError
