# One MOCAP frame of cleaned, labelled markers (topic /groundtruth/markers), written by postproc.
# Positions in the MOCAP world frame, metres; NaN where the marker stayed missing.
int64 mocap_frame           # MOCAP frame number as in the MOCAP file
int64 stamp_ns              # host time of this frame (aligned MOCAP clock), ns
string frame_id             # "world" (the MOCAP L-frame)
string[] names              # K marker labels
float64[] x                 # K values, metres
float64[] y
float64[] z
uint8[] status              # K codes: 0 missing 1 measured 2 spline 3 rigid 4 pattern 5 rejected 6 swapped 7 pca
