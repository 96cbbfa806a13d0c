# Two commands for a fresh machine:  `make demo` (set up + pretrain + evaluate)  and  `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
# A CPU build of torch; on machines with a local wheel this takes it from disk. Override e.g. TORCH=torch.
TORCH ?= torch==2.13.0
DEMO_STEPS ?= 200000
DEMO_RUN ?= runs/demo/pretrain

.PHONY: setup demo test lint bench clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH)"
	$(PY) -m pip install --quiet -e ".[test]"
	touch $@

demo: setup
	@if [ -f $(DEMO_RUN)/checkpoints/progress.json ] && [ ! -f $(DEMO_RUN)/model.zip ]; then \
		$(PY) -m training.pretrain --resume $(DEMO_RUN); \
	elif [ ! -f $(DEMO_RUN)/model.zip ]; then \
		rm -rf $(DEMO_RUN); \
		$(PY) -m training.pretrain --sim mujoco --preset fast --total-steps $(DEMO_STEPS) --out $(DEMO_RUN); \
	fi

test: setup
	$(PY) -m ruff check .
	$(PY) -m pytest

bench: setup
	$(PY) bench/env_speed.py
	$(PY) bench/sac_speed.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
