# One entry of a stream's drop ledger (topic /kinlab/drops): frames the device
# should have delivered (by frame index) that are not in the file, or frames
# written late, with the reason.
string stream               # "depth" | "color"
int64 first_index           # first device frame index concerned
int64 last_index            # last device frame index concerned (inclusive)
int64 count                 # number of frames concerned
string reason               # "device_gap" | "buffer_full_dropped" | "late" | "stopped" | ...
int64 host_time_ns          # host clock when the loss was noticed
