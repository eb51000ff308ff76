#!/usr/bin/env bash
# KickAndDefend-v0 zoo:1 (agent0_1.pt): the training phases that made it, as its manifest
# envs/zoo/KickAndDefend-v0/agent0_1.json records them (seed 4, 24354816 steps). Run from anywhere;
# the run goes to the folder the commands name. Which policy file was shipped, and how it was
# chosen, is in the manifest's notes (tools/ship_zoo.py ships it).
set -euo pipefail
cd "$(dirname "$0")/../.."
python train_zoo.py --resume results/zoo-humanoid/kd_walkto_ego_s4/state.pt --run-dir runs/zoo/kd_twalk_res --ball-target --target-inputs --ball-ahead-prob 0 --stop-iteration 2973
