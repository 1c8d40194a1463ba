# Free-space rules (SPEC §4).
tau: 0.05            # |h| < tau (m) is floor
p_free: 0.5          # uncertainty-aware rule: P(|h| < tau) > p_free
svm:
  n_patches: 1200    # training patches (balanced), from train_frames frames
  train_frames: 8
  detector:
    _target_: fusionnet.fsd.svm.HOGSVMDetector
    patch: 16
    folds: 10        # C and gamma by 10-fold cross-validation
    C: [1.0, 10.0, 100.0]
    gamma: [0.1, 1.0, 10.0]
