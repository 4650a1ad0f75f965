"""The paper's models (family "ours"): LSTM-MHSA and Set Transformer, each without and with goal
points. Importing this package registers them; `base` holds the contract adapter they share
with the VectorNet-style baseline, `features` their agent-centric inputs, `blocks` the attention
blocks."""

from mpbench.models import lstm_mhsa, set_transformer  # noqa: F401
