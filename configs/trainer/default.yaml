# Lightning Trainer arguments (instantiated by fusionnet.cli.training.make_trainer with the logger and
# a checkpoint callback).
_target_: lightning.pytorch.Trainer
accelerator: cpu
devices: 1
max_epochs: 15
log_every_n_steps: 5
deterministic: false
enable_progress_bar: true
