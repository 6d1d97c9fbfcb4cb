# sb3_meta: `make demo` runs the main job, `make test` the fast test suite. Both set up .venv first.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
# e.g. TORCH_INDEX=https://download.pytorch.org/whl/cpu for the CPU build of torch on an ordinary machine
TORCH_INDEX ?=
# One torch thread: on 2 cores the default of 2 threads makes SB3 training 5-60x slower.
export OMP_NUM_THREADS ?= 1
export MKL_NUM_THREADS ?= 1

.PHONY: install demo test test-ray test-all docs lint format type bench commit-checks clean

install: $(VENV)/.installed

$(VENV)/.installed: setup.cfg pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# The CPU build of torch first: a bare `torch` requirement would pull a multi-GB CUDA build.
	$(PY) -m pip install -q torch==2.13.0 $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX))
	$(PY) -m pip install -q -e ".[all,tests,docs]"
	touch $@

demo: install
	$(PY) -m sb3_meta demo

# Ray binds the machine's interface address outside a private network namespace: its tests run in one
# (loopback only), after removing a stale cluster file a killed run may have left. Where no namespace can be
# made, a warning on stderr counts the Ray tests that did not run, and with CI=true (.ci/run sets it) that fails.
RAY_NETNS = if unshare -n true 2>/dev/null; then \
	  unshare -n bash -c 'ip link set lo up; rm -f /tmp/ray/ray_current_cluster; $(PY) -m pytest -m "ray and not slow" -p no:xdist -q'; \
	else \
	  n=$$($(PY) -m pytest -m "ray and not slow" -p no:xdist -q --collect-only 2>/dev/null | grep -c '::'); \
	  echo "WARNING: $$n Ray tests were NOT run: no private network namespace here (unshare -n needs root or user namespaces)." >&2; \
	  if [ "$${CI:-}" = true ]; then echo "error: CI=true needs the Ray tests (CI=false runs the rest without them)." >&2; exit 1; fi; \
	fi

test: install
	$(PY) -m pytest -m "not slow and not ray" -n 2 -q
	$(RAY_NETNS)

test-ray: install
	$(RAY_NETNS)

test-all: install
	$(PY) -m pytest -m "not ray" -n 2 -q
	unshare -n bash -c 'ip link set lo up; rm -f /tmp/ray/ray_current_cluster; $(PY) -m pytest -m ray -p no:xdist -q'

# The docs site (docs/_build/html): every page rebuilt (-E), the notebooks executed in quick mode, warnings as errors.
docs: install
	$(PY) -m sphinx -b html -W --keep-going -E -q docs docs/_build/html
	@echo "Docs: docs/_build/html/index.html"

lint: install
	$(PY) -m ruff check sb3_meta tests benchmarks

format: install
	$(PY) -m ruff format sb3_meta tests benchmarks
	$(PY) -m ruff check --fix sb3_meta tests benchmarks

type: install
	$(PY) -m mypy sb3_meta

bench: install
	$(PY) benchmarks/env_throughput.py

commit-checks: lint type test

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .mypy_cache .ruff_cache docs/_build docs/notebooks
