"""The six games. Each class documents its observation layout, rewards and outcome rules."""

from envs.games.kick_and_defend import KickAndDefend
from envs.games.run_to_goal import RunToGoalAnts, RunToGoalHumans
from envs.games.sumo import SumoAnts, SumoHumans
from envs.games.you_shall_not_pass import YouShallNotPassHumans

GAMES = {g.env_id: g for g in (RunToGoalAnts, RunToGoalHumans, YouShallNotPassHumans, SumoAnts, SumoHumans, KickAndDefend)}
