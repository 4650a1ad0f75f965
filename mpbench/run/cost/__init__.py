"""The cost suites of a run: `complexity` (parameters and MACs by counter), `latency` (each
runtime against the agent count, with the map-size sweep of `map_sweep` and the compile log of
`compile_log`) and `latency_data` (the evaluated scenes themselves). Each turns the profilers'
measurements (`mpbench.profile`: counting, runtimes, timing, ONNX) into the run's records;
`mpbench.run.suites` dispatches them."""
