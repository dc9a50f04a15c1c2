"""The experiment tools: grids, sweeps, the results store, reports, fidelity and benchmarks."""
