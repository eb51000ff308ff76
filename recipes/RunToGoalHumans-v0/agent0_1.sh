#!/usr/bin/env bash
# RunToGoalHumans-v0 zoo:1 (agent0_1.pt): the training phases that made it, as its manifest
# envs/zoo/RunToGoalHumans-v0/agent0_1.json records them (seed 1, 32661504 steps). Run from anywhere;
# the run goes to the folder the commands name. Which policy file was shipped, and how it was
# chosen, is in the manifest's notes (tools/ship_zoo.py ships it).
set -euo pipefail
cd "$(dirname "$0")/../.."
python train_zoo.py --env-id RunToGoalHumans-v0 --seed 1 --total-timesteps 80000000 --hidden 128 128 --dense-floor 1.0 --goal-distance-weight 0 --unhealthy-terminate --low-z 1.0 --jump-z 2.0 --fixed-opponent-prob 0.5 --save-every 20 --tanh-mean --init-logstd -1.6 --run-dir runs/zoo/rtgh_stage_s1 --stop-iteration 689
python train_zoo.py --resume runs/zoo/rtgh_stage_s1/state.pt --env-id RunToGoalHumans-v0 --seed 1 --total-timesteps 80000000 --hidden 128 128 --dense-floor 1.0 --goal-distance-weight 0 --unhealthy-terminate --low-z 1.0 --jump-z 2.0 --fixed-opponent-prob 0.5 --save-every 20 --tanh-mean --init-logstd -1.6 --target-kl 0.02 --stop-iteration 1014
python train_zoo.py --resume runs/zoo/rtgh_stage_s1/state.pt --env-id RunToGoalHumans-v0 --seed 1 --total-timesteps 80000000 --hidden 128 128 --dense-floor 1.0 --goal-distance-weight 0 --unhealthy-terminate --low-z 1.0 --jump-z 2.0 --fixed-opponent-prob 0.5 --save-every 20 --tanh-mean --init-logstd -1.6 --target-kl 0.02 --learning-rate 1e-4 --stop-iteration 2209
python train_zoo.py --resume runs/zoo/rtgh_stage_s1/state.pt --env-id RunToGoalHumans-v0 --seed 1 --total-timesteps 80000000 --hidden 128 128 --dense-floor 1.0 --goal-distance-weight 0 --unhealthy-terminate --low-z 1.0 --jump-z 2.0 --fixed-opponent-prob 0.5 --save-every 20 --tanh-mean --init-logstd -1.6 --target-kl 0.02 --learning-rate 1e-4 --stop-iteration 2463
python train_zoo.py --resume runs/zoo/rtgh_stage_s1/state.pt --env-id RunToGoalHumans-v0 --seed 1 --total-timesteps 80000000 --hidden 128 128 --dense-floor 1.0 --goal-distance-weight 0 --unhealthy-terminate --low-z 1.0 --jump-z 2.0 --fixed-opponent-prob 0.5 --save-every 20 --tanh-mean --init-logstd -1.6 --target-kl 0.02 --learning-rate 1e-4 --detour-weight 1 --stop-iteration 3083
python train_zoo.py --resume runs/zoo/rtgh_stage_s1/state.pt --env-id RunToGoalHumans-v0 --seed 1 --total-timesteps 80000000 --hidden 128 128 --dense-floor 1.0 --goal-distance-weight 0 --unhealthy-terminate --low-z 1.0 --jump-z 2.0 --fixed-opponent-prob 0.5 --save-every 20 --tanh-mean --init-logstd -1.6 --target-kl 0.02 --learning-rate 1e-4 --detour-weight 1 --forward-weight 2.5 --stop-iteration 3987
