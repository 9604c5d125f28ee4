"""capture: devices, the recorder, the MOCAP link, and the session format (MCAP, ROS 2 CDR)."""
