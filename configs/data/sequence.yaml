# A sequence folder written by fusionnet-import (or fusionnet-simulate): beam hold-out evaluation.
#   fusionnet-eval data=sequence data.path=outputs/imported/kitti data.rings.n=64 data.keep_every=4
kind: sequence
name: sequence
path: ???
rings: {method: field, n: 16}   # field: use the stored ring; elevation / scan: estimate it
keep_every: 2
