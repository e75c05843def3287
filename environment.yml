# Conda environment for Perpetual Motion Lab, consistent with constraints.txt
# (tests/meta/test_environment.py checks every version here against the pins).
# conda env create -f environment.yml && conda activate perpetual-motion-lab
name: perpetual-motion-lab
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - numpy=2.4.6
  - matplotlib=3.11.2
  - tqdm=4.70.1
  - ipywidgets=8.1.9
  - pythreejs=2.4.2
  - pillow=13.0.0
  - jupyterlab=4.6.7
  - ipykernel=7.4.0
  - jupytext=1.19.8
  - pytest=9.2.0
  - nbval=0.11.0
  - nbformat=5.11.1
  - nbclient=0.11.0
  - scipy=1.17.1
  - numba=0.68.1
  - playwright=1.66.0
  - ruff=0.17.7
  - pip:
      - torch==2.13.0
      - bvh==0.3
      - bvhio==1.5.4
      - sphinx==9.0.4  # the course site (make site)
      - myst-nb==1.4.0
      - furo==2025.12.19
      - sphinx-mathjax-offline==0.0.2
      - -e .
