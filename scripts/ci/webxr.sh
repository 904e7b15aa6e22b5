#!/usr/bin/env bash
# WebXR end-to-end test in a real browser: Debian's Chromium (headless) driven by playwright-core,
# with Meta's IWER emulating a Quest 3, against `unibidex vr serve` and `unibidex sim --input vr`.
set -euo pipefail
cd "$(dirname "$0")/../.."
source scripts/ci/setup-browser.sh
UNIBIDEX_BIN="$bin" timeout 600 node tests/webxr/e2e.mjs
# The simulated cell inside the headset (`sim --input vr`, `eval --operator vr`; WebGL on
# SwiftShader).
UNIBIDEX_BIN="$bin" timeout 240 node tests/webxr/cell.mjs
