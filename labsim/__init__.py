"""labsim: the stand-in for the physical lab (subject, Kinect, MOCAP, board, sync box).

It emits only what real hardware would emit; the truth goes under ``truth/``,
which no stage package reads.
"""
