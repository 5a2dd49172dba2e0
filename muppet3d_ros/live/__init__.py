"""Running the live node graph as processes: the graph spec, its runner, the fault harness."""
