#!/usr/bin/env bash
# Reads a recorded dataset with cameras through the real LeRobot library (pyav and torchcodec
# video backends): scripts/check-lerobot.sh (a Python 3.12 venv with lerobot[dataset], ~6 GB).
set -euo pipefail
cd "$(dirname "$0")/../.."
bash scripts/check-lerobot.sh
