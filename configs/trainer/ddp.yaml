# Two CPU processes with DistributedDataParallel (gloo backend).
defaults:
  - default
  - _self_
devices: 2
strategy: ddp
