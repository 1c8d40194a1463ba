# Built-in scenario 1 (SPEC §5), simulated on first use. See fusionnet/data/scenarios.py.
kind: scenario
name: scenario1
scenario: 1
frames: 12           # LiDAR sweeps used (evenly spaced over the drive); null = all ~54
width: 512
height: 256
train_seed: 1        # rendering used for training (textures, noise, vibration differ)
test_seed: 0         # rendering used for evaluation: no test frame is ever trained on
cache_dir: ${paths.root_dir}/outputs/sequences
