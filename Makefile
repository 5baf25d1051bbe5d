# headpose: `make notebooks` runs the whole chain, `make test` is what CI runs.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
NOTEBOOKS := $(sort $(wildcard notebooks/[0-9][0-9]_*.ipynb))
HEADPOSE_CORPUS ?= data/synthetic
PROFILE ?= quick
SEED ?= 0
export HEADPOSE_CORPUS
# keep the two cores for the work itself: no oversubscription by BLAS or torch threads (the unit tests run
# in two processes of one thread each)
export OMP_NUM_THREADS ?= 2

.PHONY: install corpus lab notebooks paper test unit nbval clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

corpus: install
	@if [ -f "$(HEADPOSE_CORPUS)/corpus.json" ]; then echo "corpus: $(HEADPOSE_CORPUS) exists"; \
	else $(VENV)/bin/headpose corpus generate --profile $(PROFILE) --seed $(SEED) --out "$(HEADPOSE_CORPUS)"; fi
	$(VENV)/bin/headpose corpus prepare "$(HEADPOSE_CORPUS)"

# work through the notebooks by hand: JupyterLab on notebooks/, with .venv's python3 kernel (the one nbval uses)
lab: install
	$(VENV)/bin/jupyter lab --ServerApp.root_dir=notebooks $(if $(filter 0,$(shell id -u)),--allow-root)

# executed notebooks (build/notebooks) keep no progress bars (HEADPOSE_PROGRESS=0); JupyterLab shows them
notebooks: corpus
	mkdir -p build/notebooks
	@set -e; for nb in $(NOTEBOOKS); do \
		echo "== $$nb"; \
		HEADPOSE_SAVE_MEDIA=1 HEADPOSE_PROGRESS=0 $(VENV)/bin/papermill -k python3 --cwd notebooks "$$nb" "build/notebooks/$$(basename $$nb)"; \
	done
	@echo "trained models (for headpose predict):"; $(VENV)/bin/headpose models
	@echo "videos (notebook 08, full length with sound):"; ls -1 build/videos/*.mp4

# the paper's experiment at its scale (hours; resumable model by model): corpus, 11 models, results/paper/
PAPER_CORPUS ?= data/paper
paper: install
	$(VENV)/bin/headpose paper --corpus "$(PAPER_CORPUS)" $(if $(COMMIT),--commit)

unit: install
	OMP_NUM_THREADS=1 $(PY) -m pytest tests -q -n 2

nbval: install
	$(PY) -m pytest --nbval --nbval-current-env notebooks -q

test: install
	OMP_NUM_THREADS=1 $(PY) -m pytest tests -q -n 2
	$(PY) -m pytest --nbval --nbval-current-env notebooks -q

clean:
	rm -rf build "$(HEADPOSE_CORPUS)/derived"
