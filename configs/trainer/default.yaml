# Lightning Trainer arguments.
accelerator: cpu
devices: 1
max_epochs: 15
log_every_n_steps: 5
deterministic: false
enable_progress_bar: true
