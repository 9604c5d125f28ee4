# One event of the MOCAP link (topic /mocap/sync), thesis §6.4.1 Temporal Synchronization.
string kind                 # "trigger" | "frame" | "stop" | "error" | "lost"
int64 host_time_ns          # host clock: trigger sent, or the line received from the sync box
int64 mocap_frame           # MOCAP frame number as in the MOCAP file, -1 when not applicable
int64 box_time_us           # sync box clock, microseconds, -1 when not applicable
string text                 # free text (error message, raw line)
