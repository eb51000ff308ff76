# `make test` and `make demo` set up .venv once (pinned requirements), then run.
PY := .venv/bin/python
VENV_STAMP := .venv/.installed

$(VENV_STAMP): requirements.txt requirements-test.txt
	python3 -m venv .venv
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements-test.txt
	touch $(VENV_STAMP)

.PHONY: venv test demo
venv: $(VENV_STAMP)

test: $(VENV_STAMP)
	$(PY) -m pytest -q tests

demo: $(VENV_STAMP)
	$(PY) -m envs.evaluate --env-id SumoAnts-v0 --agent0 random --agent1 zero --episodes 20 --seed 0
