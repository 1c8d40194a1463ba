# The pipeline's fast preset: gp.yaml with 4 pixels of context around each 16x16 patch (was 8): about
# half the GP's time (docs/benchmarks.md gives the cost and the effect on the scores).
defaults:
  - gp
  - _self_
context: 4
