"""Independent path for the ONI tests: read every frame of an .oni straight from the OpenNI2
runtime (no kinlab code) and save them to an .npz. Run as its own process:

    python oni_dump.py FILE.oni OUT.npz
"""

import sys

import numpy as np
from openni import openni2


def main(path: str, out: str) -> None:
    openni2.initialize("/usr/lib/x86_64-linux-gnu")
    dev = openni2.Device.open_file(path.encode())
    dev.playback.set_repeat_enabled(False)
    dev.playback.set_speed(-1.0)
    ds, cs = dev.create_depth_stream(), dev.create_color_stream()
    n = {"depth": ds.get_number_of_frames(), "color": cs.get_number_of_frames()}
    ds.start()
    cs.start()
    got = {"depth": [], "color": []}
    while len(got["depth"]) < n["depth"] or len(got["color"]) < n["color"]:
        s = openni2.wait_for_any_stream([ds, cs], timeout=2.0)
        if s is None:
            raise SystemExit("runtime stopped delivering")
        f = s.read_frame()
        if s is ds:
            img = np.frombuffer(f.get_buffer_as_uint16(), dtype=np.uint16).reshape(f.height, f.width).copy()
            got["depth"].append((f.frameIndex, f.timestamp, img))
        else:
            img = np.frombuffer(f.get_buffer_as_uint8(), dtype=np.uint8).reshape(f.height, f.width, 3).copy()
            got["color"].append((f.frameIndex, f.timestamp, img))
    arrays = {}
    for k, v in got.items():
        arrays[f"{k}_index"] = np.array([i for i, _, _ in v])
        arrays[f"{k}_ts"] = np.array([t for _, t, _ in v])
        arrays[f"{k}_img"] = np.stack([im for _, _, im in v])
    np.savez(out, **arrays)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
