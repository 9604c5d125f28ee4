# Ground-truth joints at one Kinect frame (topic /groundtruth/joints), written by postproc.
# Camera frame (colour optical frame: x right, y down, z forward), metres; NaN where unknown.
int64 stamp_ns              # the Kinect frame's capture time mapped to host (FrameStamp.stamp_ns)
int64 kinect_frame          # device frame index of the depth frame (also the MCAP sequence)
float64 mocap_frame         # fractional MOCAP frame number the joints were interpolated at
string frame_id             # "kinect_color_optical_frame"
string[] names              # 14 joints: H N RS LS RE LE RW LW RH LH RK LK RA LA
float64[] x                 # metres
float64[] y
float64[] z
uint8[] flags               # per joint: 0 from measured samples, 1 interpolation spans a filled gap, 2 missing
