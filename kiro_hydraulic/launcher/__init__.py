"""Starting and watching the node graph as processes: what ``kiro run``, sweeps, tests and benchmarks use."""
