#!/usr/bin/env bash
# RunToGoalAnts-v0 zoo:4 (agent0_4.pt): the training phases that made it, as its manifest
# envs/zoo/RunToGoalAnts-v0/agent0_4.json records them (seed 1, 6995968 steps). Run from anywhere;
# the run goes to the folder the commands name. Which policy file was shipped, and how it was
# chosen, is in the manifest's notes (tools/ship_zoo.py ships it).
set -euo pipefail
cd "$(dirname "$0")/../.."
python train_zoo.py --env-id RunToGoalAnts-v0 --seed 1 --total-timesteps 6000000 --dense-anneal-frac 0.4 --ctrl-weight 0.1 --run-dir runs/zoo/RunToGoalAnts-v0_seed1 --stop-iteration 310
python train_zoo.py --env-id RunToGoalAnts-v0 --seed 1 --total-timesteps 7000000 --dense-anneal-frac 0.4 --ctrl-weight 0.1 --dense-floor 0.3 --fixed-opponent-prob 0.5 --resume runs/zoo/RunToGoalAnts-v0_seed1/state.pt --stop-iteration 450
python train_zoo.py --env-id RunToGoalAnts-v0 --seed 1 --total-timesteps 7000000 --dense-anneal-frac 0.4 --ctrl-weight 0.1 --survive-weight 3.0 --dense-floor 0.3 --fixed-opponent-prob 0.6 --resume runs/zoo/RunToGoalAnts-v0_seed1/state.pt
