# Timing of one frame of one device stream (topic /kinect/frame_stamps).
# The device timestamp is kept exactly as the device reported it; stamp_ns is
# the same instant mapped into the host clock (the Image header stamp).
string stream               # "depth" | "color" | "background_depth" | "background_color"
int64 frame_index           # device frame index (also the MCAP sequence of the Image)
int64 device_timestamp_us   # raw device timestamp, microseconds of the device clock
int64 stamp_ns              # device time mapped to host time, ns (Image header stamp)
int64 host_receive_ns       # host clock when the frame arrived, ns (the Image log_time)
