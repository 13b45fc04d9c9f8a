# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
EXTRAS := train,sim,dev
STAMP  := $(VENV)/.installed

.PHONY: demo test install clean-demo

install: $(STAMP)

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "hri needs Python 3.11 ($(PYTHON) not found; set PYTHON=...)"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e ".[$(EXTRAS)]"
	touch $(STAMP)

# The main job on the built-in simulator, end to end as far as the pipeline goes.
demo: install
	for s in A B C D E F G; do $(BIN)/hri record --subject $$s --protocol full || exit 1; done
	$(BIN)/hri recordings ls
	$(BIN)/hri recordings info $$(ls recordings/C/*.mcap | tail -1)
	$(BIN)/hri plot recording $$(ls recordings/C/*.mcap | tail -1) --start 20 --seconds 60 --out artifacts/plots/C-session.png
	rm -f artifacts/demo/C.parquet && mkdir -p artifacts/demo
	$(BIN)/hri recordings export $$(ls recordings/C/*.mcap | tail -1) --out artifacts/demo/C.parquet
	# a recorder killed mid-session: the truncated copy gives back every complete chunk
	rm -f artifacts/demo/killed.mcap artifacts/demo/recovered.mcap
	head -c 20000000 $$(ls recordings/C/*.mcap | tail -1) > artifacts/demo/killed.mcap
	$(BIN)/hri recordings recover artifacts/demo/killed.mcap --out artifacts/demo/recovered.mcap
	# segmentation by motion (paper section 2): Table 1 on subjects A-G
	for s in A B C D E F G; do $(BIN)/hri record --subject $$s --protocol segmentation || exit 1; done
	$(BIN)/hri calibrate --subject C --plot
	$(BIN)/hri plot segments $$(ls recordings/C/*.mcap | tail -1) --start 20 --seconds 60
	$(BIN)/hri eval segmentation --subjects A,B,C,D,E,F,G --experts A,B
	# gesture datasets (sections 2.2, 4.3) from the full sessions, segmented by motion with the
	# experts' thresholds: the paper calibrated on A and B only
	$(BIN)/hri calibrate --subject experts --from A,B
	$(BIN)/hri dataset build --segmentation motion --calibration artifacts/calibration/experts.json
	$(BIN)/hri dataset info
	$(BIN)/hri plot dg --label DG2 --subject A
	# classifiers (section 4.4): train on the experts, Table 2 on A-G
	$(BIN)/hri train --subjects A,B
	$(BIN)/hri eval --train A,B
	# the bundle for the cell PC (section 3): one ONNX file, verified before use
	$(BIN)/hri export
	$(BIN)/hri bundle inspect $$(ls -t artifacts/bundles/*.onnx | head -1)
	$(BIN)/hri bundle verify $$(ls -t artifacts/bundles/*.onnx | head -1)
	# the live runtime in simulation: a scripted worker asks for the screwdriver (section 3)
	$(BIN)/hri deploy --script scenarios/bring-tool.yaml --screen none --snapshot artifacts/deploy/iiwa-delivered.png
	@echo "demo done: sessions in recordings/, plots in artifacts/plots/, Table 1 in artifacts/reports/segmentation.md, datasets in artifacts/datasets/, Table 2 in artifacts/reports/eval.md, the bundle in artifacts/bundles/, the deploy transcript and iiwa snapshot in artifacts/deploy/"

test: install
	bash .ci/install-chromium  # Debian's chromium for the screen tests, when missing (they skip without it)
	$(BIN)/python -m pytest -p no:cacheprovider
