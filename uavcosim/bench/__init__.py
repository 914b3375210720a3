"""Benchmarks (``uavcosim bench ...``): :mod:`uavcosim.bench.planner` times the MDP solvers,
:mod:`uavcosim.bench.loop` the closed loop against bare JSBSim, :mod:`uavcosim.bench.campaign` a campaign's
encounters per minute and its scaling over worker processes. They report ratios measured in one run; speed
targets live here, not in timed tests."""
