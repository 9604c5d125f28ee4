# Something that happened during a recording (topic /kinlab/events).
int64 host_time_ns
string level                # "info" | "warning" | "error"
string code                 # machine-readable code, e.g. "device_stopped", "mocap_link_lost", "disk_full"
string text                 # what a person should read
