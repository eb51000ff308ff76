#!/usr/bin/env bash
# SumoAnts-v0 zoo:5 (agent0_5.pt): the training phases that made it, as its manifest
# envs/zoo/SumoAnts-v0/agent0_5.json records them (seed 1, 6995968 steps). Run from anywhere;
# the run goes to the folder the commands name. Which policy file was shipped, and how it was
# chosen, is in the manifest's notes (tools/ship_zoo.py ships it).
set -euo pipefail
cd "$(dirname "$0")/../.."
python train_zoo.py --env-id SumoAnts-v0 --seed 1 --total-timesteps 6000000 --dense-anneal-frac 0.3 --survive-weight 0.2 --push-weight 1.0 --run-dir runs/zoo/SumoAnts-v0_seed1 --stop-iteration 300
python train_zoo.py --env-id SumoAnts-v0 --seed 1 --total-timesteps 7000000 --dense-anneal-frac 0.3 --survive-weight 0.2 --push-weight 1.0 --dense-floor 0.3 --fixed-opponent-prob 0.5 --resume runs/zoo/SumoAnts-v0_seed1/state.pt --stop-iteration 360
python train_zoo.py --env-id SumoAnts-v0 --seed 1 --total-timesteps 7000000 --dense-anneal-frac 0.3 --survive-weight 0.2 --push-weight 1.0 --approach-weight 1.0 --dense-floor 0.3 --fixed-opponent-prob 0.5 --resume runs/zoo/SumoAnts-v0_seed1/state.pt
