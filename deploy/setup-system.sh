#!/bin/sh
# System packages the product needs outside Python:
#   libusb-1.0-0  - open3d's wheel links against it; without it `import open3d` fails
#   iptables, iproute2 - the network-fault tests (deploy/ namespace runner)
# As root this installs what is missing; otherwise it prints the exact command and stops.
set -eu
missing=""
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then missing="$missing libusb-1.0-0"; fi
command -v iptables >/dev/null 2>&1 || [ -x /usr/sbin/iptables ] || missing="$missing iptables"
command -v ip >/dev/null 2>&1 || [ -x /usr/sbin/ip ] || missing="$missing iproute2"
[ -z "$missing" ] && exit 0
if [ "$(id -u)" -eq 0 ]; then
  echo "setup: installing system packages:$missing"
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y -q $missing >/dev/null 2>&1 || { apt-get update -q >/dev/null && apt-get install -y -q $missing >/dev/null; }
else
  echo "setup: missing system packages:$missing" >&2
  echo "run:   sudo apt-get install -y$missing" >&2
  exit 1
fi
