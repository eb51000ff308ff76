#!/usr/bin/env bash
# RunToGoalAnts-v0 zoo:6 (agent0_6.pt): the training phases that made it, as its manifest
# envs/zoo/RunToGoalAnts-v0/agent0_6.json records them (seed 12, 12779520 steps). Run from anywhere;
# the run goes to the folder the commands name. Which policy file was shipped, and how it was
# chosen, is in the manifest's notes (tools/ship_zoo.py ships it).
set -euo pipefail
cd "$(dirname "$0")/../.."
python train_zoo.py --env-id RunToGoalAnts-v0 --seed 12 --total-timesteps 14000000 --ctrl-weight 0.2 --jump-penalty 1 --dense-anneal-frac 0.5 --fixed-opponent-prob 0.5 --unhealthy-terminate --run-dir runs/zoo/RunToGoalAnts-v0_seed12 --stop-iteration 1220
python train_zoo.py --env-id RunToGoalAnts-v0 --seed 12 --total-timesteps 14000000 --ctrl-weight 0.2 --jump-penalty 1 --dense-anneal-frac 0.5 --fixed-opponent-prob 0.5 --unhealthy-terminate --low-z 0.32 --detour-weight 1 --dense-floor 0.2 --resume runs/zoo/RunToGoalAnts-v0_seed12/state.pt --stop-iteration 1560
