"""A run: its folder and records (`records`, `context`), the suites (`suites`, `accuracy`,
`runtime_accuracy`), `predict` (a split to a file) and `score` (a file against a split),
and the processes and ranks that share the work (`shards`, `distributed`)."""
