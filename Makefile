# Two commands for a fresh machine:  `make demo` (set up, pretrain, evaluate, plot, video, fine-tune in the LBM,
# compare)  and  `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
# A CPU build of torch; on machines with a local wheel this takes it from disk. Override e.g. TORCH=torch.
TORCH ?= torch==2.13.0
DEMO_STEPS ?= 200000
DEMO ?= runs/demo
DEMO_RUN := $(DEMO)/pretrain
# the demo's fine-tuning in the LBM: preset and LBM env steps (cpu: dx 0.02 m, about 1.5 s per episode)
DEMO_LBM ?= cpu
DEMO_FT_STEPS ?= 1000
DEMO_FT := $(DEMO)/finetune
# pytest worker processes: the suite's time is mostly Taichi compiling kernels, one core per process
TEST_WORKERS ?= 2

.PHONY: setup demo test test-slow lint bench clean

setup: $(VENV)/.installed

# the tested versions (constraints.txt; `pip install -e .` alone takes the ranges in pyproject.toml)
$(VENV)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH)"
	$(PY) -m pip install --quiet -c constraints.txt -e ".[test,cluster]"
	touch $@

demo: setup
	@if [ -f $(DEMO_RUN)/checkpoints/progress.json ] && [ ! -f $(DEMO_RUN)/model.zip ]; then \
		$(PY) -m training.pretrain --resume $(DEMO_RUN); \
	elif [ ! -f $(DEMO_RUN)/model.zip ]; then \
		rm -rf $(DEMO_RUN); \
		$(PY) -m training.pretrain --sim mujoco --preset fast --total-steps $(DEMO_STEPS) --out $(DEMO_RUN); \
	fi
	$(PY) -m transfer.curves $(DEMO_RUN) --out $(DEMO)/learning_curve.png --overwrite
	$(PY) -m transfer.evaluate --controller baseline $(DEMO_RUN)/model.zip --out $(DEMO)/eval --overwrite
	$(PY) -m transfer.render --controller $(DEMO_RUN)/model.zip --direction 60 --out $(DEMO)/video_60deg.mp4 --overwrite
	@if [ -f $(DEMO_FT)/checkpoints/progress.json ] && [ ! -f $(DEMO_FT)/model.zip ]; then \
		$(PY) -m transfer.finetune --resume $(DEMO_FT); \
	elif [ ! -f $(DEMO_FT)/model.zip ]; then \
		rm -rf $(DEMO_FT); \
		$(PY) -m transfer.finetune --init $(DEMO_RUN) --resolution $(DEMO_LBM) --total-steps $(DEMO_FT_STEPS) \
			--critic-warmup 200 --out $(DEMO_FT); \
	fi
	$(PY) -m transfer.compare --pretrained $(DEMO_RUN) --finetuned $(DEMO_FT) --directions 60,150 --trials 1 \
		--out $(DEMO)/compare --overwrite
	@echo "demo outputs in $(DEMO)/: learning_curve.png, eval/ (table.md, metrics.json, figures), video_60deg.mp4,"
	@echo "  finetune/ (the policy fine-tuned in the LBM), compare/ (report.md: MuJoCo vs zero-shot vs fine-tuned)"

test: setup
	$(PY) -m ruff check .
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile -m "not slow"

# the 3-D twins of 2-D checks and the longest validation cases (CI runs them after `make test`)
test-slow: setup
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile -m slow

bench: setup
	$(PY) bench/env_speed.py
	$(PY) bench/sac_speed.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
