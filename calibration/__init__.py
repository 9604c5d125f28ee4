"""calibration: colour intrinsics and the Camera-to-World transform (thesis §6.4.1)."""
