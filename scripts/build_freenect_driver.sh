#!/usr/bin/env bash
# Build and install libfreenect's OpenNI2 driver, so a Microsoft Kinect v1 (USB 045e:02ae)
# opens through the OpenNI2 runtime as `kinlab record ... --device openni` (URI freenect://0).
# Debian ships OpenNI2 with the PS1080 driver (PrimeSense / Asus Xtion) but no freenect driver.
# Facts behind each step: ../shared/OPENNI2.md. Run as root on Debian; not part of the default set-up.
#
#   bash scripts/build_freenect_driver.sh            # build in a temporary folder and install
#   KEEP_BUILD=/tmp/fn bash scripts/build_freenect_driver.sh   # keep the build folder
#   BUILD_ONLY=1 KEEP_BUILD=/tmp/fn bash scripts/build_freenect_driver.sh   # build, install nothing
#   FAKENECT=1 ...   # also runs under fakenect playback (scripts/freenect_fakenect_patch.py; its changes
#                    # for fakenect are guarded by $FAKENECT_PATH, so a real Kinect sees the original driver)
#                    # and installs fakenect itself (Debian libfreenect-bin)
#   CACHE=DIR ...    # keep the built driver as DIR/libFreenectDriver.so.0 with a stamp of these two scripts:
#                    # a later run with the same scripts uses it at once (nothing downloaded or built);
#                    # tests/capture/test_kinect_fakenect.py runs FAKENECT=1 BUILD_ONLY=1 CACHE=.venv/kinlab-freenect
set -euo pipefail
here=$(dirname "$(readlink -f "$0")")

cached=""
if [ -n "${CACHE:-}" ]; then
  mkdir -p "$CACHE"
  CACHE=$(readlink -f "$CACHE")
  stamp="$(cat "$here/build_freenect_driver.sh" "$here/freenect_fakenect_patch.py" | sha256sum | cut -c1-16)${FAKENECT:+ fakenect}"
  if [ -f "$CACHE/libFreenectDriver.so.0" ] && [ "$(cat "$CACHE/stamp" 2>/dev/null)" = "$stamp" ]; then
    cached="$CACHE/libFreenectDriver.so.0"
    echo "build_freenect_driver: using the cached build $cached"
    if [ -n "${BUILD_ONLY:-}" ]; then exit 0; fi
  fi
fi

if [ "$(id -u)" -ne 0 ]; then
  echo "build_freenect_driver: run as root (it installs Debian packages and the driver)" >&2
  exit 2
fi
export DEBIAN_FRONTEND=noninteractive
if [ -n "$cached" ]; then lib=$cached; fi

if [ -z "$cached" ]; then  # (to "built (not cached)" below)
# 1. a deb-src entry, so `apt-get source` finds Debian's libfreenect (0.5.x) source
if ! grep -rqs '^deb-src' /etc/apt/sources.list /etc/apt/sources.list.d/ && \
   ! grep -rqs 'Types:.*deb-src' /etc/apt/sources.list.d/ ; then
  codename=$(. /etc/os-release && echo "$VERSION_CODENAME")
  echo "build_freenect_driver: adding deb-src for $codename"
  key=/usr/share/keyrings/debian-archive-keyring.gpg
  {
    echo "Types: deb-src"
    echo "URIs: http://deb.debian.org/debian"
    echo "Suites: $codename"
    echo "Components: main"
    # same Signed-By as Debian's own debian.sources, or apt refuses the conflicting entries
    [ -f "$key" ] && echo "Signed-By: $key"
  } > /etc/apt/sources.list.d/kinlab-deb-src.sources
fi
apt-get update -qq
# 2. build tools; OpenNI2 runtime + headers (the driver loads into it); fakenect for FAKENECT=1
apt-get install -y -qq dpkg-dev cmake g++ make pkg-config libusb-1.0-0-dev libopenni2-0 libopenni2-dev \
  ${FAKENECT:+libfreenect-bin} >/dev/null

work=${KEEP_BUILD:-$(mktemp -d /tmp/kinlab-freenect.XXXXXX)}
mkdir -p "$work"
cd "$work"
# 3. Debian's libfreenect source (unpacked, no build dependencies pulled)
# (a mirror without the .debian.tar.xz still serves the upstream tarball, hash-checked by apt:
# the OpenNI2 driver needs none of Debian's patches)
apt-get source -qq libfreenect || echo "build_freenect_driver: apt-get source incomplete; using the upstream tarball"
src=$(find . -maxdepth 1 -type d -name 'libfreenect-*' | head -n 1)
if [ -z "$src" ]; then
  orig=$(find . -maxdepth 1 -name 'libfreenect_*.orig.tar.*' | head -n 1)
  [ -n "$orig" ] && tar xf "$orig"
  src=$(find . -maxdepth 1 -type d -name 'libfreenect*' | head -n 1)
fi
[ -n "$src" ] || { echo "build_freenect_driver: apt-get source libfreenect gave no source folder" >&2; exit 1; }
# 3b. fakenect support (a Kinect v1 without hardware: tests/capture/test_kinect_fakenect.py)
if [ -n "${FAKENECT:-}" ]; then
  python3 "$here/freenect_fakenect_patch.py" "$src"
fi
# 4. only the OpenNI2 driver; g++ >= 12 needs -fpermissive for this source
cmake -S "$src" -B build -DBUILD_OPENNI2_DRIVER=ON -DBUILD_EXAMPLES=OFF -DBUILD_FAKENECT=OFF \
      -DBUILD_C_SYNC=OFF -DBUILD_CPP=OFF -DBUILD_PYTHON=OFF -DCMAKE_BUILD_TYPE=Release \
      -DCMAKE_CXX_FLAGS=-fpermissive >/dev/null
cmake --build build -j"$(nproc)" >/dev/null
lib=$(find build -name 'libFreenectDriver.so*' -type f | head -n 1)
[ -n "$lib" ] || { echo "build_freenect_driver: the build produced no libFreenectDriver.so" >&2; exit 1; }
lib="$work/$lib"
if [ -n "${CACHE:-}" ]; then
  install -m 0644 "$lib" "$CACHE/libFreenectDriver.so.0.tmp"
  mv "$CACHE/libFreenectDriver.so.0.tmp" "$CACHE/libFreenectDriver.so.0"
  echo "$stamp" > "$CACHE/stamp"
  lib="$CACHE/libFreenectDriver.so.0"
  echo "build_freenect_driver: cached as $lib"
fi

if [ -n "${BUILD_ONLY:-}" ]; then
  echo "build_freenect_driver: built $lib (BUILD_ONLY: not installed)"
  if [ -n "${CACHE:-}" ] && [ -z "${KEEP_BUILD:-}" ]; then rm -rf "$work"; fi
  exit 0
fi
fi  # built (not cached)
# 5. install next to Debian's drivers; Debian's runtime loads only lib*.so.0 names
runtime=$(dpkg -L libopenni2-0 | grep -m1 '/libOpenNI2\.so\.0$')
drivers="$(dirname "$runtime")/OpenNI2/Drivers"
install -m 0644 "$lib" "$drivers/libFreenectDriver.so.0"
echo "build_freenect_driver: installed $drivers/libFreenectDriver.so.0"

# 6. let non-root users open the Kinect (camera, motor, audio interfaces)
cat > /etc/udev/rules.d/51-kinect.rules <<'RULES'
SUBSYSTEM=="usb", ATTR{idVendor}=="045e", ATTR{idProduct}=="02ae", MODE="0666"
SUBSYSTEM=="usb", ATTR{idVendor}=="045e", ATTR{idProduct}=="02b0", MODE="0666"
SUBSYSTEM=="usb", ATTR{idVendor}=="045e", ATTR{idProduct}=="02ad", MODE="0666"
RULES
udevadm control --reload-rules 2>/dev/null || true
[ -n "${KEEP_BUILD:-}" ] || [ -z "${work:-}" ] || rm -rf "$work"
echo "build_freenect_driver: done. Plug the Kinect in, then: .venv/bin/kinlab record test_out --device openni --seconds 2"
