#!/usr/bin/env bash
# KickAndDefend-v0 zoo:1 (agent0_1.pt): the training phases that made it, as its manifest
# envs/zoo/KickAndDefend-v0/agent0_1.json records them (seed 4, 24354816 steps). Run from anywhere;
# the run goes to the folder the commands name. Which policy file was shipped, and how it was
# chosen, is in the manifest's notes (tools/ship_zoo.py ships it).
set -euo pipefail
cd "$(dirname "$0")/../.."
python train_zoo.py --resume results/zoo-humanoid/kd_walkto_ego_s4/state.pt --run-dir runs/zoo/kd_twalk_res --env-id KickAndDefend-v0 --seed 4 --total-timesteps 40000000 --hidden 128 128 --tanh-mean --init-logstd -1.6 --target-kl 0.02 --learning-rate 3e-4 --forward-weight 0 --ball-goal-weight 0 --ball-progress --ball-own-approach --ball-ahead-prob 0 --ball-ahead-angle 3.14159 --ball-ahead-distance 4.0 --dense-floor 1.0 --unhealthy-terminate --low-z 1.0 --jump-z 2.0 --fixed-opponent-prob 1.0 --save-every 20 --ego-frame --init-policies results/zoo-humanoid/kd_fast_g20_s4/policy_agent0.pt - --frozen-role 1 --physics-threads 1 --ball-distance-weight 5 --low-penalty 300 --ball-target --target-inputs --stop-iteration 2973
