"""Patch libfreenect 0.5.x's OpenNI2 driver so it also runs under fakenect (libfreenect's playback library).

Used by ``FAKENECT=1 bash scripts/build_freenect_driver.sh``. The fakenect changes (1-4, 6) are guarded at
run time by the ``FAKENECT_PATH`` environment variable (set only for fakenect playback), so with a real
Kinect the driver does what the original does; 5, 7 and 8 (marked "Always") fix the driver's own races
and an uninitialised member, which a real Kinect meets too, only less often. Why each change is needed
(found by running Debian's fakenect, libfreenect-bin 0.5.3, under OpenNI2 2.2.0.33):

1. ``Driver::initialize`` reads ``dev->usb_cam.VID/PID`` of the opened device: fakenect's device handle
   is a dummy pointer (``(freenect_device *)1234``) -> SIGSEGV. Under fakenect: the Kinect v1's ids.
2. ``FreenectDevice::setFlag`` calls ``freenect_set_flag``, which fakenect does not provide, so the
   driver's statically linked real one dereferences the dummy handle. Under fakenect: a no-op.
3. fakenect serves only ``FREENECT_DEPTH_11BIT`` (it asserts on any other format); the driver asks for
   ``FREENECT_DEPTH_REGISTERED`` / ``FREENECT_DEPTH_MM``. Under fakenect: the driver asks for 11-bit and
   converts each raw disparity to millimetres (``mm = 123.6 tan(raw / 2842.5 + 1.1863)``, the OpenKinect
   approximation; 2047 = no reading) — a dump is written with its inverse (tests/capture/fakenect_dump.py).
4. At the dump's end ``freenect_process_events`` returns -1 and the driver's event thread throws, which
   aborts the process. Under fakenect: the event thread ends, frames stop — the device stopping.
5. fakenect's ``freenect_stop_video/depth`` return 0 even when nothing runs, so the C++ wrapper's
   constructor (re)starts both streams and frames arrive before OpenNI2 created the stream objects
   -> the driver's callbacks dereference NULL. Always: a frame for a stream not created is ignored.
6. For the same reason frames reach a stream at the very moment OpenNI2 starts it (a real Kinect's
   first frame comes ~0.1 s or more after the start); about every second start then crashed in
   ``populateFrame`` (SIGSEGV / heap corruption). Under fakenect: a stream ignores frames for its
   first 1 s (kinlab sets up both streams meanwhile; at load ~60 that took more than 0.3 s).
7. Always: the event thread's frame callback read ``depth``/``color`` while ``destroyStream`` deleted the
   stream (fakenect's stop only clears a flag the thread tested before its sleep). The callbacks now load
   the stream pointer atomically inside an in-flight count; ``destroyStream`` unpublishes the pointer,
   waits (at most 2 s) until no callback is in flight, then deletes it (if one is still in flight, the
   stream is leaked rather than freed under it). With a real Kinect the same window exists, shorter.
   Found by reading the code after 8., not seen crashing on its own.
8. Always: ``VideoStream::running`` was never initialised (the constructor's list leaves it out), and the
   constructors of the depth and colour streams start libfreenect's streams, so a stream that OpenNI2 had
   created but not started built frames whenever the heap left a non-zero byte there: under fakenect,
   where frames flow at once, 9 of 20 check/record runs crashed (SIGSEGV in
   ``DepthStream::populateFrame`` called from the event thread during ``create_color_stream``, or
   ``malloc(): invalid size``, heap corruption; load ~15, 2026-12-17 11:27). Initialised to false.

Usage: python3 scripts/freenect_fakenect_patch.py LIBFREENECT_SOURCE_DIR
"""

from __future__ import annotations

import sys
from pathlib import Path

CONVERT = """
#include <cmath>
#include <cstdlib>
// kinlab fakenect support (scripts/freenect_fakenect_patch.py): raw 11-bit disparity -> mm
static inline uint16_t kinlab_fakenect_raw_to_mm(uint16_t raw)
{
  if (raw >= 2047) return 0;
  const double mm = 123.6 * std::tan(raw / 2842.5 + 1.1863);
  return (mm > 0.0 && mm < 10000.0) ? static_cast<uint16_t>(mm + 0.5) : 0;
}
"""

INFLIGHT = """    // kinlab fakenect (scripts/freenect_fakenect_patch.py, 7.): callbacks in flight on the event thread
    int kinlab_inflight = 0;
    void kinlab_enter() { __atomic_add_fetch(&kinlab_inflight, 1, __ATOMIC_SEQ_CST); }
    void kinlab_leave() { __atomic_sub_fetch(&kinlab_inflight, 1, __ATOMIC_SEQ_CST); }
    bool kinlab_quiet()  // true once no callback is in flight (<= 2 s); false: keep the stream (a leak, not a crash)
    {
      for (int i = 0; i < 2000 && __atomic_load_n(&kinlab_inflight, __ATOMIC_SEQ_CST) > 0; i++)
        usleep(1000);
      return __atomic_load_n(&kinlab_inflight, __ATOMIC_SEQ_CST) == 0;
    }
"""

EDITS = [
    (
        "OpenNI2-FreenectDriver/src/DeviceDriver.cpp",
        [
            (
                "          info.usbVendorId = dev->usb_cam.VID;\n          info.usbProductId = dev->usb_cam.PID;",
                '          info.usbVendorId = getenv("FAKENECT_PATH") ? 0x045e : dev->usb_cam.VID;  // kinlab fakenect\n'
                '          info.usbProductId = getenv("FAKENECT_PATH") ? 0x02ae : dev->usb_cam.PID;',
            ),
            (
                "      depth->buildFrame(data, timestamp);",
                "      kinlab_enter();  // kinlab fakenect: a stream not created yet or being destroyed (7.)\n"
                "      DepthStream* d = __atomic_load_n(&depth, __ATOMIC_SEQ_CST);\n"
                "      if (d) d->buildFrame(data, timestamp);\n"
                "      kinlab_leave();",
            ),
            (
                "      color->buildFrame(data, timestamp);",
                "      kinlab_enter();\n"
                "      ColorStream* c = __atomic_load_n(&color, __ATOMIC_SEQ_CST);\n"
                "      if (c) c->buildFrame(data, timestamp);\n"
                "      kinlab_leave();",
            ),
            (
                "    ColorStream* color;\n    DepthStream* depth;\n",
                "    ColorStream* color;\n    DepthStream* depth;\n" + INFLIGHT,
            ),
            (
                """      if (pStream == color)
      {
        Freenect::FreenectDevice::stopVideo();
        delete color;
        color = NULL;
      }
      if (pStream == depth)
      {
        Freenect::FreenectDevice::stopDepth();
        delete depth;
        depth = NULL;
      }""",
                """      if (pStream == color)  // kinlab fakenect (7.): unpublish, wait for a callback in flight, then delete
      {
        Freenect::FreenectDevice::stopVideo();
        ColorStream* c = color;
        __atomic_store_n(&color, (ColorStream*)NULL, __ATOMIC_SEQ_CST);
        if (kinlab_quiet()) delete c;
      }
      if (pStream == depth)
      {
        Freenect::FreenectDevice::stopDepth();
        DepthStream* d = depth;
        __atomic_store_n(&depth, (DepthStream*)NULL, __ATOMIC_SEQ_CST);
        if (kinlab_quiet()) delete d;
      }""",
            ),
            ('#include "ColorStream.hpp"', '#include "ColorStream.hpp"\n#include <unistd.h>'),
        ],
    ),
    (
        "wrappers/cpp/libfreenect.hpp",
        [
            (
                "\t\t\treturn freenect_set_flag(m_dev, flag, value ? FREENECT_ON : FREENECT_OFF);",
                '\t\t\tif (getenv("FAKENECT_PATH")) return 0;  // kinlab fakenect: no freenect_set_flag there\n'
                "\t\t\treturn freenect_set_flag(m_dev, flag, value ? FREENECT_ON : FREENECT_OFF);",
            ),
            (
                '\t\t\t\t\tstd::stringstream ss;\n\t\t\t\t\tss << "Cannot process freenect events',
                '\t\t\t\t\tif (getenv("FAKENECT_PATH")) break;  // kinlab fakenect: the dump\'s end\n'
                '\t\t\t\t\tstd::stringstream ss;\n\t\t\t\t\tss << "Cannot process freenect events',
            ),
            ("#include <stdexcept>", "#include <stdexcept>\n#include <cstdlib>"),
        ],
    ),
    (
        "OpenNI2-FreenectDriver/src/VideoStream.hpp",
        [
            (
                "      if (!running)\n        return;\n",
                "      if (!running)\n        return;\n"
                '      if (getenv("FAKENECT_PATH") && kinlab_since_start() < 1.0)\n'
                "        return;  // kinlab fakenect: no frame in a stream's first 1 s (see the patch script)\n",
            ),
            (
                "    OniStatus start()\n    {\n      running = true;",
                "    double kinlab_started = 0;\n"
                "    double kinlab_since_start() const\n"
                "    {\n"
                "      timespec t;\n"
                "      clock_gettime(CLOCK_MONOTONIC, &t);\n"
                "      return t.tv_sec + 1e-9 * t.tv_nsec - kinlab_started;\n"
                "    }\n"
                "    OniStatus start()\n    {\n"
                "      { timespec t; clock_gettime(CLOCK_MONOTONIC, &t); kinlab_started = t.tv_sec + 1e-9 * t.tv_nsec; }\n"
                "      running = true;",
            ),
            ('#include "Utility.hpp"', '#include "Utility.hpp"\n#include <cstdlib>\n#include <ctime>'),
            (
                "      frame_id(1),\n      device(device),\n",
                "      frame_id(1),\n      device(device),\n      running(false),  // kinlab fakenect (8.): was never initialised\n",
            ),
        ],
    ),
    (
        "OpenNI2-FreenectDriver/src/DepthStream.cpp",
        [
            (
                '#include "DepthStream.hpp"',
                '#include "DepthStream.hpp"\n' + CONVERT,
            ),
            (
                "    format = FREENECT_DEPTH_REGISTERED;\n",
                "    format = FREENECT_DEPTH_REGISTERED;\n"
                '  if (getenv("FAKENECT_PATH"))  // kinlab fakenect: it serves raw 11-bit only\n'
                "    format = FREENECT_DEPTH_11BIT;\n",
            ),
            (
                "  // copy stream buffer from freenect\n",
                "  // copy stream buffer from freenect\n"
                '  if (getenv("FAKENECT_PATH"))  // kinlab fakenect: raw disparity -> mm, in place\n'
                "  {\n"
                "    uint16_t* raw = static_cast<uint16_t*>(data);\n"
                "    for (int i = 0; i < video_mode.resolutionX * video_mode.resolutionY; i++)\n"
                "      raw[i] = kinlab_fakenect_raw_to_mm(raw[i]);\n"
                "  }\n",
            ),
        ],
    ),
]


def main(src: str) -> int:
    root = Path(src)
    for rel, edits in EDITS:
        p = root / rel
        text = p.read_text()
        if "kinlab fakenect" in text:
            continue  # already patched
        for old, new in edits:
            if text.count(old) != 1:
                print(f"freenect_fakenect_patch: {p}: expected text not found once: {old[:60]!r}", file=sys.stderr)
                return 1
            text = text.replace(old, new)
        p.write_text(text)
        print(f"freenect_fakenect_patch: patched {rel}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
