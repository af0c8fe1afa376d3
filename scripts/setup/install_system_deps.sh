#!/usr/bin/env bash
# System libraries the Python wheels load at run time: EGL/Mesa for MuJoCo's offscreen rendering,
# libusb and libgomp for Open3D. Installs only what is missing (needs root or sudo for apt-get).
set -euo pipefail
need=()
for pkg in libegl1 libgl1 libgl1-mesa-dri libgles2 libusb-1.0-0 libgomp1; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
[ ${#need[@]} -eq 0 ] && exit 0
echo "installing system packages: ${need[*]}"
sudo_cmd=""
[ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
$sudo_cmd apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
