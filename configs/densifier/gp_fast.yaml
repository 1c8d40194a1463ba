# The pipeline's fast preset: gp.yaml with at most 128 returns per window (those nearest the patch
# centre): about 0.4x the GP's time, its depth error on development renderings 3 and 5 no worse
# (docs/benchmarks.md gives the cost and the effect on the scores).
defaults:
  - gp
  - _self_
max_points: 128
