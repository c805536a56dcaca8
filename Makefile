# Everything runs from .venv; `make explore` and `make test` set it up on a fresh machine.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup explore video test bench clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

# The main job: an exploration run of RoI-A with the shipped policy.
explore: $(STAMP)
	$(BIN)/python -m eval.explore --roi A --seed 0 --out runs/roi_A_seed0

# The same run with a chase-camera time-lapse (video.mp4, video_frames.png); a few minutes longer (CPU rendering).
video: $(STAMP)
	$(BIN)/python -m eval.explore --roi A --seed 0 --out runs/roi_A_seed0_video --video

test: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadgroup -q

bench: $(STAMP)
	$(BIN)/python -m eval.bench_sensors
	$(BIN)/python -m eval.bench_mapping
	$(BIN)/python -m eval.bench_planning
	$(BIN)/python -m eval.bench_render
	$(BIN)/python -m eval.bench_terrain

clean:
	rm -rf $(VENV) runs
