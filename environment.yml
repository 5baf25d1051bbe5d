# conda env create -f environment.yml && conda activate headpose
name: headpose
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - torch==2.13.0
      - -e .[dev]
