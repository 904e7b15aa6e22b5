#!/usr/bin/env bash
# Creates .venv at the repository root and installs every scripts/ci/requirements-*.txt.
set -euo pipefail
cd "$(dirname "$0")/../.."
if [[ ! -x .venv/bin/python ]]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
args=()
for r in scripts/ci/requirements-*.txt; do args+=(-r "$r"); done
.venv/bin/python -m pip install --quiet --disable-pip-version-check "${args[@]}"
