# Perpetual Motion Lab. Two commands on a fresh machine:
#   make lab    create .venv with the tested pins and open JupyterLab on notebooks/
#   make test   same set-up, then the fast tests (under 10 minutes on 2 cores: the library, the
#               conventions, a browser smoke test, nbval of the quick notebooks)
# make test-all runs every test (nbval over every notebook; what CI runs, .ci/run);
# make lab-student opens JupyterLab on the student edition; make site builds the course site.
# On Linux, `make lab TORCH=cpu` (or `make test TORCH=cpu`) installs PyTorch's CPU-only build from
# PyTorch's own wheel index instead of PyPI's default Linux wheel (the CUDA build, several GB);
# on macOS and Windows PyPI's wheel is already CPU-only, so the default stays as it is.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PORT   ?= 8888
LAB_ARGS ?=
# Jupyter refuses to run as root without --allow-root (containers, CI)
ROOT_FLAG := $(if $(filter 0,$(shell id -u)),--allow-root,)
TORCH ?=
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu

.PHONY: lab lab-student test test-all venv notebooks student site samples corpus pretrained benchmark benchmark-test constraints clean

venv: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
ifeq ($(TORCH),cpu)
	$(PY) -m pip install --quiet --no-deps -c constraints.txt --index-url $(TORCH_INDEX) torch
endif
	$(PY) -m pip install --quiet -c constraints.txt -e ".[lab,dev,site]"
	touch $@

lab: venv
	$(VENV)/bin/jupyter lab --notebook-dir=notebooks --ip=127.0.0.1 --port=$(PORT) $(ROOT_FLAG) $(LAB_ARGS)

# The fast tier: every test but those marked `full` (lab.pytest_plugin marks the notebooks whose
# measured execution time exceeds its FAST_NOTEBOOK_S, and tests/ marks its long tests).
test: venv
	$(PY) -m pytest -m "not full"

# Everything: the fast tier and the full one (nbval over every notebook, the long tests).
test-all: venv
	$(PY) -m pytest

# Sync each notebook with its script (notebooks/NAME.py, jupytext; the file edited last wins), then
# re-execute it in place, top to bottom (commit the result). NB="03_elbo 07_evaluation": only those.
NB ?=
notebooks: venv
	$(PY) -m lab.notebooks $(NB)

# The student edition: solutions removed, a check cell after every exercise, the figures kept
# (dist/student/, not committed); lab-student builds it and opens JupyterLab on it.
student: venv
	$(PY) -m lab.student --out dist/student

lab-student: student
	$(VENV)/bin/jupyter lab --notebook-dir=dist/student --ip=127.0.0.1 --port=$(PORT) $(ROOT_FLAG) $(LAB_ARGS)

# The course site (dist/site/, not committed): the executed notebooks as they are stored, never
# re-executed, with the syllabus, the figures and the 3D players drawn from their saved state.
site: venv
	$(PY) -m lab.site --out dist/site

# Rebuild data_samples/ from the raw DeepMimic clips committed in data_samples/raw/.
samples: venv
	$(PY) -m lab.data.build_samples

# Rebuild data_samples/cmu/ (the corpus) from the CMU FBX archives in ../shared/mocap/cmu_fbx{,_more}/ (about 8 min on 2 cores).
corpus: venv
	$(PY) -m lab.data.corpus

# Retrain the shipped pretrained model (the exact command is in lab/pretrained/README.md).
pretrained: venv
	$(PY) -m lab.pretrained.train_shipped

# Speed against the machine's limit (generation, about 2 min; training old vs new, about 6 min),
# then the 10-minute rollouts from the validation subjects' seeds with every target and its verdict.
# `make benchmark BENCH_ARGS="--minutes 1 --max-clips 6"` for a quick look at the rollouts
BENCH_ARGS ?=
benchmark: venv
	$(PY) benchmarks/generation_speed.py
	$(PY) benchmarks/training_speed.py
	$(PY) benchmarks/perpetual_rollout.py $(BENCH_ARGS)

# The test subjects, scored once per shipped model and recorded in lab/pretrained/README.md.
benchmark-test: venv
	$(PY) benchmarks/perpetual_rollout.py --split test --record

constraints: venv
	{ head -n 2 constraints.txt; $(PY) -m pip freeze --exclude-editable | sed 's/+cpu$$//'; } > constraints.new && mv constraints.new constraints.txt

clean:
	rm -rf $(VENV) artifacts .pytest_cache dist
