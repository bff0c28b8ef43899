#!/usr/bin/env bash
# Retrain the shipped checkpoints from their configs and write them to assets/checkpoints/,
# so a user can evaluate and render a trained fleet without training first:
#   training/ship_checkpoints.sh      (from anywhere; about 7 minutes per config on 2 cores,
#   the fleet-scale ones about 25, 31 and 19)
# AGVSIM and PYTHON override the command and interpreter (default .venv/bin/agvsim, .venv/bin/python). Each run trains runs/<name>/ afresh
# (same config and seed: the same weights), then its checkpoint.pt is copied to
# assets/checkpoints/<name>.pt without the per-episode history ('rows', over 1 MB for 6000
# episodes; it stays in runs/<name>/metrics.csv), so the shipped file stays small. Weights,
# optimiser, config, layout and RNG states are kept: it loads in `agvsim evaluate --checkpoint`
# and `agvsim render --checkpoint` like any checkpoint.
set -euo pipefail
cd "$(dirname "$0")/.."
AGVSIM="${AGVSIM:-.venv/bin/agvsim}"
PYTHON="${PYTHON:-.venv/bin/python}"
mkdir -p assets/checkpoints
# ship CONFIG FILE TARGET: train training/CONFIG.toml afresh, ship runs/CONFIG/FILE as TARGET.pt.
ship() {
    local name="$1" file="$2" target="$3"
    rm -rf "runs/$name"
    "$AGVSIM" train --config "training/$name.toml" --quiet
    "$PYTHON" - "runs/$name/$file" "assets/checkpoints/$target.pt" <<'PY'
import sys

import torch

from agvsim.rl.checkpoint import load_checkpoint, save_checkpoint

source, target = sys.argv[1:]
load_checkpoint(source)  # refuse to ship a checkpoint that does not load
data = torch.load(source, map_location="cpu", weights_only=True)
payload = {key: value for key, value in data.items() if key not in ("format", "version")}
save_checkpoint(target, {**payload, "rows": []})
load_checkpoint(target)
PY
    echo "shipped assets/checkpoints/$target.pt ($(wc -c < "assets/checkpoints/$target.pt") bytes)"
}
for name in generalist-5agv-lstm generalist-10agv-lstm lifelong-5agv-lstm lifelong-10agv-lstm; do
    ship "$name" checkpoint.pt "$name"
done
# The fleet-scale policy (README "Fleet-scale policy"): its last policy (best.pt, the best sum of
# rewards of its evaluations, delivered half as many tasks), about 26 minutes on 2 cores.
ship fleet-local-curriculum checkpoint.pt fleet-local-lstm
# The fleet-scale policy trained behind the PIBT collision shield (docs/fleet.md, "Training behind
# the shield"): its best.pt, the best greedy shielded evaluation of 128 AGVs on warehouse-10x10.
ship fleet-local-shielded-noim best.pt fleet-shielded-lstm
# That policy fine-tuned for the paper's episodes behind the same shield (docs/fleet.md, "Episode
# mode on the paper warehouse"): its best.pt; it starts from fleet-shielded-lstm.pt just shipped.
ship fleet-paper-episode best.pt fleet-paper-episode-lstm
