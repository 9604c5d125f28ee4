# Body-part detections of one depth frame (topic /tracker/detections in tracking.mcap), written by the
# tracker (thesis §6.1). Camera frame (colour optical frame: x right, y down, z forward), metres.
int64 stamp_ns              # the depth frame's capture time, host clock (its FrameStamp.stamp_ns)
int64 kinect_frame          # device frame index of the depth frame (also the MCAP sequence)
string frame_id             # "kinect_color_optical_frame"
bool empty                  # true: nothing in the foreground (no body), all arrays empty / NaN
float64[] cand_x            # Tier-2 interest points (every candidate endpoint body part), metres
float64[] cand_y
float64[] cand_z
float32[] cand_u            # their image positions, pixels
float32[] cand_v
string[] names              # endpoint identities, in order: H RHd LHd RFt LFt (head, hands, feet)
float64[] x                 # identified endpoint positions, metres; NaN where not identified
float64[] y
float64[] z
int32[] source              # per identity: index into the candidates, -1 where not identified
