#!/usr/bin/env bash
# WebXR end-to-end test in a real browser: Debian's Chromium (headless) driven by playwright-core,
# with Meta's IWER emulating a Quest 3, against `unibidex vr serve` and `unibidex sim --input vr`.
set -euo pipefail
cd "$(dirname "$0")/../.."
root=$(pwd)

if [[ ! -x /usr/bin/chromium ]]; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends chromium >/dev/null
fi
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends nodejs npm >/dev/null
fi

bin="${UNIBIDEX_BIN:-$root/target/debug/unibidex}"
if [[ ! -x "$bin" ]]; then
  cargo build -p unibidex-cli
fi

(cd tests/webxr && npm ci --no-audit --no-fund --loglevel=error)
UNIBIDEX_BIN="$bin" timeout 600 node tests/webxr/e2e.mjs
