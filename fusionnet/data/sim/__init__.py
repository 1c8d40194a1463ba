"""The built-in scenarios: seeded procedural scenes with hazards, vectorised ray casting, the camera
and VLP-16 rendering with ground truth, and ``fusionnet-simulate``'s body."""
