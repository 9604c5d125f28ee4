"""postproc: MOCAP files to per-Kinect-frame joint ground truth (thesis §6.4.1, §6.4.3)."""
