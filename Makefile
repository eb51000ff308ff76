# `make test` and `make demo` set up .venv once (pinned requirements), then run.
PY := .venv/bin/python
VENV_STAMP := .venv/.installed

# Then the project itself, editable and without deps (the pinned files have them), so that
# `python -m envs.evaluate` works from any directory.
$(VENV_STAMP): requirements.txt requirements-test.txt pyproject.toml
	python3 -m venv .venv
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements-test.txt
	$(PY) -m pip install --quiet --no-deps -e .
	touch $(VENV_STAMP)

.PHONY: venv test demo
venv: $(VENV_STAMP)

# lint and format check first (pyproject.toml [tool.ruff]), then the tests: one worker per core,
# an idle worker takes over tests queued for the other (worksteal: files run whole, the last
# one, the zoo's replays, kept one core busy for four minutes)
test: $(VENV_STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	$(PY) -m pytest -q -n auto --dist worksteal tests

# A short attack on the shipped RunToGoalAnts victim (4 iterations, ~65k steps, about half a minute
# on 2 cores), then 100 rounds of the saved attacker against it.
demo: $(VENV_STAMP)
	$(PY) ppo_rnd_victim_aware.py --env-id RunToGoalAnts-v0 --total-timesteps 65536 --save-model --eval-episodes 20 --run-dir runs/demo --overwrite
	$(PY) -m envs.evaluate --env-id RunToGoalAnts-v0 --agent0 zoo:1 --agent1 runs/demo/attacker.pt --episodes 100 --seed 0
