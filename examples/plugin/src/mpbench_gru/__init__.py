"""An example mpbench plug-in: the model `gru_mlp` (`mpbench_gru.model`)."""

__version__ = "0.1.0"
