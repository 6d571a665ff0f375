# Software of every rule when run with `--software-deployment-method conda` (`--sdm conda`).
# The same packages as pyproject.toml's dependencies; scatterlib itself is installed into the
# environment from this checkout by scatterlib.post-deploy.sh. Without --sdm conda the rules use
# whatever `scatterlib` is on PATH (the README's venv).
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - numpy>=1.26
  - numba>=0.59
  - h5py>=3.10
  - scipy>=1.11
  - emcee>=3.1
  - matplotlib-base>=3.8
  - pyopencl>=2024.1
  - pocl
  - pyyaml>=6
  - xarray>=2024.1
  - h5netcdf>=1.3
  - corner>=2.2
