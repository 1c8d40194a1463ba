# Ablation: spatial closeness only (the grey-level factor switched off); otherwise as gp.yaml.
defaults:
  - gp
  - override kernel: spatial
  - _self_
