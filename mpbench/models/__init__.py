"""Models: the registry (`registry`: `register_model`, `create_model`, `list_models`), the torch
adapter every torch model shares (`base`), its agent-centric inputs (`features`), the attention
blocks (`blocks`), the map-based goal points (`goals`), the paper's models (`lstm_mhsa`,
`set_transformer`, `set_transformer_paper`, family "ours") and the comparison systems of
Table 2 (`reference/`).
Importing this package imports none of them (nor torch): the registry imports the models it
registers when it is first asked."""
