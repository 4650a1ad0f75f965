"""An example mpbench plug-in: the model `gru_mlp` (`mpbench_gru.model`); its version is the
distribution's (`importlib.metadata.version("mpbench-gru-example")`), set in pyproject.toml."""
