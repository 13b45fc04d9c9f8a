# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
EXTRAS := train,sim,dev
STAMP  := $(VENV)/.installed

.PHONY: demo test install repro

install: $(STAMP)

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "hri needs Python 3.11 ($(PYTHON) not found; set PYTHON=...)"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e ".[$(EXTRAS)]"
	touch $(STAMP)

# The whole pipeline as DVC stages (dvc.yaml, params.yaml): reruns only what changed.
repro: install
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/dvc repro

# The main job on the built-in simulator: the pipeline, the paper's two tables, the bundle, and
# the live runtime with a scripted worker fetching a screwdriver from the simulated iiwa.
demo: repro
	@echo; echo "== Table 1: segmentation error (paper section 4.3) =="; sed -n '/^## calibrated on/,/^Paper/p' artifacts/reports/segmentation.md
	@echo; echo "== Table 2: classification accuracy, hri next to the paper (section 4.4) =="; sed -n '/^## Accuracy/,/^## Timing/p' artifacts/reports/eval.md | sed '$$d'
	@echo; echo "== Gestures from the stream: the bundle live on every subject's shift (hri eval stream) =="; sed -n '/^| subject/,$$p' artifacts/reports/stream.md
	$(BIN)/hri bundle inspect artifacts/bundles/hri-1.0.0.onnx
	$(BIN)/hri bundle verify artifacts/bundles/hri-1.0.0.onnx
	rm -f artifacts/deploy/bring-tool.jsonl artifacts/deploy/bring-tool.summary.json artifacts/deploy/iiwa-delivered.png  # deploy never overwrites
	$(BIN)/hri deploy artifacts/bundles/hri-1.0.0.onnx --script bring-tool --screen none \
	  --log artifacts/deploy/bring-tool.jsonl --snapshot artifacts/deploy/iiwa-delivered.png
	@echo "demo done: Table 1 in artifacts/reports/segmentation.md, Table 2 in artifacts/reports/eval.md, the bundle in artifacts/bundles/, the deploy transcript and the iiwa at the delivered pose in artifacts/deploy/"

# One pytest-xdist worker per core; a test file stays on one worker, so its module fixtures are built once.
test: install
	bash .ci/install-chromium  # Debian's chromium for the screen tests, when missing (they fail without it)
	$(BIN)/python -m pytest -p no:cacheprovider -n auto --dist loadfile
