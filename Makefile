# Two set-up commands (see README): `make demo` runs the main job, `make test` runs the tests.
# Both create .venv with a Python 3.12 found by tools/find-python.sh.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint typecheck bench venv clean

venv: $(STAMP)

# gym-aloha (its bimanual ViperX MJCF is a test fixture) pins an older mujoco than ours, so it is
# installed without its dependencies; the LeRobot plugins under plugins/ are separate distributions.
$(STAMP): pyproject.toml Makefile $(wildcard plugins/*/pyproject.toml)
	@test -x $(PY) || "$$(tools/find-python.sh)" -m venv $(VENV)
	$(PY) -m pip install --upgrade --quiet pip
	$(PY) -m pip install --quiet -e '.[dev,bench]'
	$(PY) -m pip install --quiet --no-deps 'gym-aloha>=0.1.1,<0.2'
	$(PY) -m pip install --quiet -e plugins/lerobot_teleoperator_it2pf -e plugins/lerobot_robot_it2pf_sim
	@touch $(STAMP)

demo: $(STAMP)
	$(PY) -m torch_it2pf.demo

test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

typecheck: $(STAMP)
	$(PY) tools/typecheck.py

bench: $(STAMP)
	for b in benchmarks/[!_]*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) outputs .pytest_cache
