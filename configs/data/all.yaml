# The six built-in scenarios (SPEC §5), simulated on first use and cached.
# Train/test: every scenario is rendered twice; train_seed frames train the SVM and the heads,
# test_seed frames (different textures, noise, vibration, dropouts) are scored. Never mixed.
kind: scenario
scenarios: [1, 2, 3, 4, 5, 6]
frames: 12           # LiDAR sweeps per scenario and rendering, evenly spaced over the drive (null = all 54)
width: 512
height: 256
train_seed: 1
test_seed: 0
cache_dir: ${paths.root_dir}/outputs/sequences
