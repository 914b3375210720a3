"""Benchmarks (``uavcosim bench ...``): :mod:`uavcosim.bench.planner` times the MDP solvers,
:mod:`uavcosim.bench.loop` the closed loop against bare JSBSim. They report ratios measured in one run; speed
targets live here, not in timed tests."""
