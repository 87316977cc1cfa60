"""Benchmarks: numerical stability of every engine (timestep sweeps, energy drift, stiffness
sweeps, long runs, memory) and the cost of granbench's own steps around an engine run.
`python3 -m granbench.bench stability|overhead` writes the results under bench/results/."""
