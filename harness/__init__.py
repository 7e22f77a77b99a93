"""The Python harness of the FMUs: co-simulation through fmpy, README generators, benchmarks."""
