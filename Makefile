# Set-up and the everyday commands. Every target installs what is missing first, and a second
# run with nothing to install does no network work (a stamp file keyed on pyproject.toml).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-$(shell cksum pyproject.toml | cut -d' ' -f1)
APT_PACKAGES := libusb-1.0-0 libgomp1 libvulkan1 mesa-vulkan-drivers xvfb
# The compiled kernels (numba, cache=True) compiled once at install, not on a user's first map:
# redone after an install and whenever a kernel's source changes (numba's cache is keyed on it).
KERNELS := $(VENV)/.kernels-ready
KERNEL_SOURCES := $(wildcard workbench/maps/_kernels/*.py) workbench/filters/_daf_kernels.py \
  drivers/lms2xx/_kernels.py

.PHONY: help test lint format sysdeps install test-browser clean bench paper demo faults docs

help:
	@echo "make test    run the test suite"
	@echo "make lint    ruff check + format check"
	@echo "make demo    the main job on the simulated yard through the virtual LMS291 -> runs/demo"
	@echo "             (a fresh demo replaces runs/demo when complete: --force)"
	@echo "make bench   throughput table (medians, x sensor rate, x Open3D SOR) -> bench.json"
	@echo "make faults  fault campaign: garbling, kill -9, bit flips, fuzzer -> runs/faults/faults.json"
	@echo "make paper   the paper's results beside ours (table + figures in runs/paper)"
	@echo "make docs    the manual and the API reference (MkDocs, --strict) -> site/"

sysdeps:
	@missing=""; for p in $(APT_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "installing Debian packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing; \
	  else \
	    echo "Open3D needs Debian packages that are missing:$$missing"; \
	    echo "Run:  sudo apt-get update && sudo apt-get install -y$$missing"; \
	    echo "then run make again."; exit 1; \
	  fi; \
	fi

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python >= 3.11 is needed; set PYTHON=python3.11")'
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[test,dev]'
	@rm -f $(VENV)/.installed-*
	@touch $@

$(KERNELS): $(STAMP) $(KERNEL_SOURCES)
	$(BIN)/python -m workbench.app.kernels
	@touch $@

#: the Khronos glTF validator, the reader the GLB conformance test runs (npm; best effort:
#: without node the test says it skips)
GLTF_VALIDATOR := $(VENV)/node/node_modules/gltf-validator

$(GLTF_VALIDATOR):
	@if command -v npm >/dev/null; then \
	  npm install --silent --no-audit --no-fund --prefix $(VENV)/node gltf-validator@2.0.0-dev.3.10 \
	    || echo "npm could not install gltf-validator: its conformance test skips"; \
	else echo "no npm: the Khronos glTF validator test skips"; fi

install: sysdeps $(STAMP) $(KERNELS) $(GLTF_VALIDATOR)

test: install
	@NODE_PATH=$(abspath $(VENV))/node/node_modules $(BIN)/python -m pytest; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests: failing on purpose"; fi; exit $$rc

bench: install
	$(BIN)/python -m experiments.bench --out bench.json
	PYTHONPATH=. $(BIN)/python docs/snippets.py bench bench.json docs/generated/bench.md

faults: install
	$(BIN)/python -m experiments.faults --out runs/faults/faults.json --force

demo: install
	$(BIN)/workbench demo --out runs/demo --force

paper: install
	$(BIN)/python -m experiments.paper --out runs/paper
	PYTHONPATH=. $(BIN)/python docs/snippets.py paper runs/paper docs/generated/paper.md
	@if [ -d ../shared/data/real ]; then \
		$(BIN)/python -m experiments.realdata --acceptance --out runs/paper/realdata; \
	else echo "make paper: ../shared/data/real absent, real-data acceptance skipped"; fi

docs: install
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict -d site

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: install
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

test-browser: install
	@command -v chromium >/dev/null || { apt-get update -qq && apt-get install -y -qq chromium; }
	$(BIN)/python -m pytest tests -k chromium -rs

clean:
	rm -rf $(VENV) build site *.egg-info .pytest_cache
