# make demo : set up .venv (first run only), then sim + mapper + recorder for one large-scale day (lockstep)
#             with the shipped DRMARL model; prints the metrics table and the bag's path
# make test : set up .venv (first run only), lint (ruff check) and run the whole test suite
# make test-fast : the same lint, then the tests not marked ros (node processes over DDS) or slow (under a minute)
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

# DDS must never leave loopback (every process started from here inherits this): discovery on localhost, and
# Fast DDS with the project's profile, which binds UDP to 127.0.0.1 only (chute_mapper/ros/dds.py, docs/reliability.md)
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp
export FASTRTPS_DEFAULT_PROFILES_FILE := $(CURDIR)/chute_mapper/config/fastdds_localhost.xml
export FASTDDS_DEFAULT_PROFILES_FILE := $(CURDIR)/chute_mapper/config/fastdds_localhost.xml
export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: demo test test-fast lint bench venv report ablation levers ceiling models bags clean

venv: $(STAMP)

$(PY):
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else "chute_mapper needs Python 3.11, $(PYTHON) is " + sys.version.split()[0])'
	$(PYTHON) -m venv $(VENV)

# Re-running does not reinstall: the stamp is newer than what it depends on.
$(STAMP): $(PY) requirements.txt constraints.txt setup.py setup.cfg package.xml
	$(PY) -m pip install --quiet -r requirements.txt -c constraints.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e . 2>&1 | grep -v -e '^\s*$$' -e 'Editable' -e '\*\*\*' -e '!!' -e 'folders in your working' -e 'name as your package' -e 'WheelFile' || true
	touch $(STAMP)

demo: $(STAMP)
	$(PY) launch_scripts/sim_and_mapper.py --scenario large_scale --group 21 --days 1 --model default

# lint and import order (ruff.toml); `ruff format` is not part of the check
lint: $(STAMP)
	$(VENV)/bin/ruff check .

test: lint
	$(PY) -m pytest -q

test-fast: lint
	$(PY) -m pytest -q -m "not ros and not slow"

bench: $(STAMP)
	$(PY) bench/sim_speed.py
	$(PY) bench/allocation.py
	$(PY) bench/training.py
	$(PY) bench/ros_latency.py
	$(PY) bench/sweep.py
	$(PY) bench/shift_monitor.py

# docs/results.md and its plots: trains every method (hours; finished runs under runs/report are reused)
# the training runs are Ray tasks on a local cluster, started inside a private network namespace (loopback only)
# where this machine allows one (launch_scripts/private_netns.py says which); RAY_ADDRESS=HOST:PORT joins a cluster
report: $(STAMP)
	$(PY) launch_scripts/private_netns.py -- $(PY) -m chute_mapper.reports.results --runs runs/report --out docs

# docs/learning_ablation.md's "Issue 10's levers" section (about an hour on 2 cores; finished runs are reused)
levers: $(STAMP)
	$(PY) launch_scripts/private_netns.py -- $(PY) -m chute_mapper.reports.levers --runs runs/levers --out docs

# docs/learning_ablation.md's section on the ceiling of Q_CB's hit rate (reads the report's and the levers' runs)
ceiling: $(STAMP)
	$(PY) -m chute_mapper.reports.cb_ceiling --out docs

ablation: $(STAMP)
	$(PY) launch_scripts/private_netns.py -- $(PY) -m chute_mapper.reports.ablation --runs runs/ablation --out docs

# copy the models the shipping rule picks into the package (what the mapper serves as 'default')
# the shipping rule on validation days only: simplified over the report's DRMARL runs, large_scale over the levers'
models: $(STAMP)
	$(PY) -m chute_mapper.reports.ship_models --scenario simplified --choose runs/report/simplified/seed_*/drmarl_cb \
		runs/report/simplified/seed_*/drmarl_cb_online runs/report/simplified/seed_*/drmarl_exhaustive runs/report/simplified/seed_*/drmarl_random \
		--reproduce "$(PY) launch_scripts/private_netns.py -- $(PY) -m chute_mapper.reports.results --runs runs/report --out docs"
	$(PY) -m chute_mapper.reports.ship_models --scenario large_scale --choose runs/levers/lockstep/seed* runs/levers/reactive_hint/seed* \
		runs/levers/warm_start/seed* runs/levers/DQfD_during_RL/seed* runs/levers/induction/seed* \
		runs/levers/induction_rule/seed* runs/levers/lighter_imitation/seed* runs/levers/Q_CB_online/seed* \
		runs/levers/chute_price_0.005/seed* runs/levers/chute_price_0.02/seed* runs/levers/fewer_updates/seed* \
		runs/levers/larger_batches/seed* \
		--reproduce "$(PY) launch_scripts/private_netns.py -- $(PY) -m chute_mapper.reports.levers --runs runs/levers --out docs"

# the shipped recordings: two synthetic-history days of each of the 21 groups, and one demo run
bags: $(STAMP)
	rm -rf bags/history bags/demo
	$(PY) launch_scripts/sim_and_mapper.py --scenario large_scale --source history \
	    --history-dates $$($(VENV)/bin/chute-mapper history --pick 2 --dates-only) --days 0 --model default \
	    --bag bags/history --run-dir runs/bags_history
	$(PY) launch_scripts/sim_and_mapper.py --scenario large_scale --group 21 --days 1 --seed 0 --model default \
	    --bag bags/demo --run-dir runs/bags_demo

clean:
	rm -rf $(VENV) build *.egg-info
