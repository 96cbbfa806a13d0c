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
# `make results`: the paper's protocol for the shipped policies (policies/) in both fidelities, Fig. 6 and
# docs/results.md, no training (1 h 51 min on 2 cores with a one-core job beside them, 2026-12-24);
# RESULTS_TRIALS=1 for a quicker look
RESULTS_DIRECTIONS ?= 15:165:15
RESULTS_TRIALS ?= 5
RESULTS := docs/results
# the resolution error bar: the controllers again at refined2, RESULTS_FINER_DIRECTIONS x 1 trial
RESULTS_FINER_DIRECTIONS ?= 60,150
# the bang-bang upper bound again with the body boundary of the earlier fine-tunes (docs/results/*_refined)
RESULTS_IB := --lbm body=ib --lbm wall=no_slip --lbm coupling_intervals=1
# pytest worker processes: the suite's time is mostly Taichi compiling kernels, one core per process
TEST_WORKERS ?= 2

.PHONY: setup demo results test test-slow lint bench clean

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
	$(PY) -m evaluation.curves $(DEMO_RUN) --out $(DEMO)/learning_curve.png --overwrite
	$(PY) -m evaluation.evaluate --controller baseline $(DEMO_RUN)/model.zip --out $(DEMO)/eval --overwrite
	$(PY) -m evaluation.render --controller $(DEMO_RUN)/model.zip --direction 60 --out $(DEMO)/video_60deg.mp4 --overwrite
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

results: setup
	$(PY) -m transfer.compare --pretrained policies/pretrained_plain --finetuned policies/finetuned_plain_refined \
		--directions $(RESULTS_DIRECTIONS) --trials $(RESULTS_TRIALS) --out $(RESULTS)/protocol_plain --overwrite
	$(PY) -m transfer.compare --pretrained policies/pretrained_calib_rand \
		--finetuned policies/finetuned_calib_rand_refined --directions $(RESULTS_DIRECTIONS) \
		--trials $(RESULTS_TRIALS) --out $(RESULTS)/protocol_calib_rand --overwrite
	$(PY) -m evaluation.evaluate --controller baseline policies/pretrained_plain/model.zip --directions=-180:180:15 \
		--trials $(RESULTS_TRIALS) --out $(RESULTS)/circle_plain --overwrite
	$(PY) -m evaluation.evaluate --fluid-config docs/results/calibrate_refined/fluid.yaml --controller baseline \
		policies/pretrained_calib_rand/model.zip --directions=-180:180:15 --trials $(RESULTS_TRIALS) \
		--out $(RESULTS)/circle_calib_rand --overwrite
	$(PY) -m evaluation.bang_bang --out $(RESULTS)/bang_bang_mujoco --overwrite
	$(PY) -m evaluation.bang_bang --sim lbm --resolution refined --out $(RESULTS)/bang_bang_lbm --overwrite
	$(PY) -m evaluation.bang_bang --sim lbm --resolution refined $(RESULTS_IB) --out $(RESULTS)/bang_bang_lbm_ib \
		--overwrite
	for arm in plain calib_rand; do $(PY) -m evaluation.evaluate --sim lbm --resolution refined2 \
		--controller baseline policies/pretrained_$$arm/model.zip policies/finetuned_$${arm}_refined/model.zip \
		--directions $(RESULTS_FINER_DIRECTIONS) --trials 1 --out $(RESULTS)/finer_$$arm --overwrite || exit 1; done
	$(PY) -m evaluation.flow_figure --controller policies/finetuned_plain_refined/model.zip --direction 45 \
		--resolution refined --out docs/figures/results_fig6_45deg.png --overwrite
	$(PY) -m transfer.results_page --arm plain=$(RESULTS)/protocol_plain \
		--arm "calibrated + randomized=$(RESULTS)/protocol_calib_rand" --finer plain=$(RESULTS)/finer_plain \
		--finer "calibrated + randomized=$(RESULTS)/finer_calib_rand" --circle plain=$(RESULTS)/circle_plain \
		--circle "calibrated + randomized=$(RESULTS)/circle_calib_rand" --bang-bang MuJoCo=$(RESULTS)/bang_bang_mujoco \
		--bang-bang "LBM refined=$(RESULTS)/bang_bang_lbm" --bang-bang "LBM refined, IB=$(RESULTS)/bang_bang_lbm_ib" \
		--flow docs/figures/results_fig6_45deg.png \
		--out docs/results.md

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
