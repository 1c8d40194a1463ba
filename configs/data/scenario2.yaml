# Built-in scenario 2 (SPEC §5), simulated on first use into cache_dir. See fusionnet/data/sim/scenarios.py.
defaults:
  - all
  - _self_
scenarios: [2]
