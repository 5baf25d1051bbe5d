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

.PHONY: install corpus lab notebooks smoke paper test unit nbval clean

install: $(STAMP)

# uv installs what pip would, from the same wheels (PIP_FIND_LINKS: where a torch wheel lies on disk), in a
# fraction of pip's time: the install is part of every CI run
$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet uv==0.13.15
	$(VENV)/bin/uv pip install --quiet --python $(PY) $(if $(PIP_FIND_LINKS),--find-links $(PIP_FIND_LINKS)) \
		torch==2.13.0 -e '.[dev]'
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

# a first look in under a minute: a tiny corpus, one utterance of A's speech, the head that a shipped model
# predicts for it, and one still of that head beside the recorded listener (build/smoke/still.png)
SMOKE := build/smoke
define SMOKE_SPEECH
from headpose_lib.core.conventions import n_samples_for_frames as n
from headpose_lib.corpus.audio import write_wav
from headpose_lib.corpus.load import load_corpus
from headpose_lib.corpus.prepare import load_prepared
c = load_corpus("$(SMOKE)/corpus")
u = max((u for u in load_prepared(c.root).utterances(role="speaker") if u.speaker == "A"), key=lambda u: u.n_frames)
write_wav("$(SMOKE)/speech.wav", c.session(u.session).audio("A")[n(u.start_frame):n(u.end_frame)])
open("$(SMOKE)/utterance", "w").write(u.utt_id)
print(f"{u.utt_id}: {u.n_frames} frames of A speaking, cut to $(SMOKE)/speech.wav")
endef
export SMOKE_SPEECH
smoke: install
	$(VENV)/bin/headpose corpus generate --profile tiny --seed 0 --out $(SMOKE)/corpus --overwrite
	$(VENV)/bin/headpose corpus prepare $(SMOKE)/corpus
	$(PY) -c "$$SMOKE_SPEECH"
	$(VENV)/bin/headpose predict $(SMOKE)/speech.wav --model paper:speaker_A --role speaker --out $(SMOKE)/predicted.csv
	$(VENV)/bin/headpose render --corpus $(SMOKE)/corpus --utterance $$(cat $(SMOKE)/utterance) \
		--speaker-motion $(SMOKE)/predicted.csv --still 2.0 --out $(SMOKE)/still.png
	@echo "open $(SMOKE)/still.png: A's predicted head beside B's recorded listening head, with the speech and angles"

# the paper's experiment at its scale (hours; resumable model by model): corpus, 11 models, results/paper/
PAPER_CORPUS ?= data/paper
paper: install
	$(VENV)/bin/headpose paper --corpus "$(PAPER_CORPUS)" $(if $(COMMIT),--commit)

UNIT := OMP_NUM_THREADS=1 $(PY) -m pytest tests -q -n 2 --durations=10
NBVAL := $(PY) -m pytest --nbval --nbval-current-env notebooks -q --durations=10

unit: install
	$(UNIT)

nbval: install
	$(NBVAL)

# the unit tests run beside the notebooks at a lower priority: they take the core that the notebooks' cells
# between trainings leave idle, not the cores a training uses. Jupyter starts each kernel in a session of its own,
# and Linux shares the CPU between sessions (autogroup) before it looks at a process's nice, so the unit tests get
# a session of their own too, at nice 10 (the plain nice counts where sessions are not grouped). The notebooks'
# report comes as they run, the unit tests' (build/unit.log) once both have ended
test: install
	@mkdir -p build; setsid -w sh -c '{ echo 10 > /proc/self/autogroup; } 2>/dev/null; exec nice -n 10 "$$@"' unit \
	  env $(UNIT) -p no:cacheprovider > build/unit.log 2>&1 & unit=$$!; \
	$(NBVAL); nb=$$?; wait $$unit; u=$$?; echo "== the unit tests (tests/)"; cat build/unit.log; \
	exit $$((nb || u))

clean:
	rm -rf build "$(HEADPOSE_CORPUS)/derived"
