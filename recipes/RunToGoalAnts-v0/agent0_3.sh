#!/usr/bin/env bash
# RunToGoalAnts-v0 zoo:3 (agent0_3.pt): the training phases that made it, as its manifest
# envs/zoo/RunToGoalAnts-v0/agent0_3.json records them (seed 3, 5980160 steps). Run from anywhere;
# the run goes to the folder the commands name. Which policy file was shipped, and how it was
# chosen, is in the manifest's notes (tools/ship_zoo.py ships it).
set -euo pipefail
cd "$(dirname "$0")/../.."
python train_zoo.py --env-id RunToGoalAnts-v0 --seed 3 --total-timesteps 14000000 --dense-anneal-frac 0.5 --ctrl-weight 0.2 --jump-penalty 1.0 --jump-z 1.0 --fixed-opponent-prob 0.5 --run-dir runs/zoo/RunToGoalAnts-v0_seed3 --stop-iteration 730
