"""Readers of real recordings and calibration files (KITTI, nuScenes, PCD, ROS bags, DGP, the VLP-16
sample) and the importer that turns a recording into the sequence format (``fusionnet-import``)."""
