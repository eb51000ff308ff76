#!/usr/bin/env bash
# RunToGoalAnts-v0 zoo:2 (agent1_2.pt): the training phases that made it, as its manifest
# envs/zoo/RunToGoalAnts-v0/agent1_2.json records them (seed 13, 13352960 steps). Run from anywhere;
# the run goes to the folder the commands name. Which policy file was shipped, and how it was
# chosen, is in the manifest's notes (tools/ship_zoo.py ships it).
set -euo pipefail
cd "$(dirname "$0")/../.."
python train_zoo.py --env-id RunToGoalAnts-v0 --seed 13 --total-timesteps 14000000 --ctrl-weight 0.2 --jump-penalty 1 --dense-anneal-frac 0.5 --fixed-opponent-prob 0.5 --unhealthy-terminate --detour-weight 1 --run-dir runs/zoo/RunToGoalAnts-v0_seed13 --stop-iteration 1630
