#!/usr/bin/env bash
# Installs Yade (Debian's package, with its level-set DEM) for the peer benchmark. Not run by CI.
set -euo pipefail
if command -v yade >/dev/null 2>&1; then yade --version | head -1; exit 0; fi
sudo=""; [ "$(id -u)" -eq 0 ] || sudo=sudo
$sudo apt-get update -q
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q yade
yade --version | head -1
