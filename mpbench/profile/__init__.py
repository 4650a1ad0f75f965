"""The efficiency profilers: parameters, MAC / FLOP counts with coverage (`counting`), CPU latency
(`timing`), ONNX Runtime (`onnx`), this machine's compute floor (`floor`) and latency fits (`fit`).
They see a model only through the contract (`module`, `example_inputs(n_agents)`, `predict`)."""
