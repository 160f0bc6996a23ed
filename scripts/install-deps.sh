#!/usr/bin/env bash
# Installs the Debian 12 packages twinsert builds and tests with, then the viewer's npm packages at
# the versions viewer/package-lock.json pins (into viewer/node_modules). Idempotent: a package that
# is already installed is left alone, apt-get runs only when something is missing, and npm only
# when the lock changed since the last install.
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(
  build-essential cmake make pkg-config python3
  libbullet-dev libbullet-extras-dev libeigen3-dev libompl-dev libassimp-dev liburdfdom-dev
  nlohmann-json3-dev libgtest-dev libgmock-dev libbenchmark-dev
  libboost-filesystem-dev libboost-serialization-dev libboost-system-dev
  clang libclang-rt-14-dev  # make fuzz (libFuzzer)
  nodejs chromium           # the viewer's browser test (Node's test runner, playwright-core, headless Chromium)
)
# The machine's Node.js may come with its own npm; Debian's is a separate package.
if ! command -v npm > /dev/null; then packages+=(npm); fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
else
  echo "install-deps: installing ${missing[*]}"
  sudo_cmd=()
  if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
  export DEBIAN_FRONTEND=noninteractive
  # Package lists may be empty on a fresh machine.
  "${sudo_cmd[@]}" apt-get update -q
  "${sudo_cmd[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# npm ci installs exactly the lock's versions, checked against its integrity hashes. The copy of
# the lock kept beside them says which lock node_modules holds.
stamp=viewer/node_modules/.twinsert-installed-lock.json
if ! cmp -s viewer/package-lock.json "$stamp" 2> /dev/null; then
  echo "install-deps: npm ci (viewer/package-lock.json)"
  npm ci --prefix viewer --no-audit --no-fund
  cp viewer/package-lock.json "$stamp"
fi
