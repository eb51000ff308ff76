#!/usr/bin/env bash
# SumoAnts-v0 zoo:2 (agent1_2.pt): the training phases that made it, as its manifest
# envs/zoo/SumoAnts-v0/agent1_2.json records them (seed 2, 2998272 steps). Run from anywhere;
# the run goes to the folder the commands name. Which policy file was shipped, and how it was
# chosen, is in the manifest's notes (tools/ship_zoo.py ships it).
set -euo pipefail
cd "$(dirname "$0")/../.."
python train_zoo.py --env-id SumoAnts-v0 --seed 2 --total-timesteps 3000000 --dense-anneal-frac 0.3 --survive-weight 0.2 --push-weight 1.0 --approach-weight 1.0 --dense-floor 0.3 --fixed-opponent-prob 0.5 --run-dir runs/zoo/SumoAnts-v0_seed2
