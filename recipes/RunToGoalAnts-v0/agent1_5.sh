#!/usr/bin/env bash
# RunToGoalAnts-v0 zoo:5 (agent1_5.pt): the training phases that made it, as its manifest
# envs/zoo/RunToGoalAnts-v0/agent1_5.json records them (seed 2, 2998272 steps). Run from anywhere;
# the run goes to the folder the commands name. Which policy file was shipped, and how it was
# chosen, is in the manifest's notes (tools/ship_zoo.py ships it).
set -euo pipefail
cd "$(dirname "$0")/../.."
python train_zoo.py --env-id RunToGoalAnts-v0 --seed 2 --total-timesteps 3000000 --dense-anneal-frac 0.4 --ctrl-weight 0.1 --survive-weight 3.0 --dense-floor 0.3 --fixed-opponent-prob 0.6 --run-dir runs/zoo/RunToGoalAnts-v0_seed2
