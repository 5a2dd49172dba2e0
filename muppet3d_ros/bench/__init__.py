"""Benchmarks, one module per stage; each ``run_bench(quick)`` returns rows of measured figures."""
