"""What every layer shares: the `Scene` record and its `Task`, the model contract, errors and
logging, atomic writes and locks, the environment and devices, and worker processes that end
with mpbench."""
