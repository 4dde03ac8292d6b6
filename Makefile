# SPDX-License-Identifier: GPL-3.0-or-later
# The two README commands, plus the pieces they are made of.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# Blender 4.2 LTS as a module, for the cross-version shader tests (bpy is its only need).
VENV42 := .venv-bpy42
# The newest Blender line (5.2 LTS, whose OSL texture() path changed) needs Python 3.13:
# tested where this machine has one (on PATH or in pyenv), skipped where not.
VENV52 := .venv-bpy52
PYTHON313 ?= $(shell for p in python3.13 $(HOME)/.pyenv/versions/3.13*/bin/python3.13; do \
	$$p -c 'import venv, ensurepip' >/dev/null 2>&1 && { echo $$p; break; }; done)
# Blender platforms whose wheels `make extension` ships, e.g. "linux-x64 windows-x64
# macos-arm64 macos-x64" (one zip each); empty: this machine's, one zip.
PLATFORMS ?=

.PHONY: setup demo test osl-header extension clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $@

$(VENV42)/.installed:
	$(PYTHON) -m venv $(VENV42)
	$(VENV42)/bin/python -m pip install --quiet --upgrade pip
	$(VENV42)/bin/python -m pip install --quiet "bpy==4.2.23"
	touch $@

$(VENV52)/.installed:
	$(PYTHON313) -m venv $(VENV52)
	$(VENV52)/bin/python -m pip install --quiet --upgrade pip
	$(VENV52)/bin/python -m pip install --quiet "bpy==5.2.4"
	touch $@

setup: $(VENV)/.installed

demo: setup
	$(BIN)/python -m ewa_texture_filter demo -o out/demo

test: setup $(VENV42)/.installed $(if $(PYTHON313),$(VENV52)/.installed) extension
	$(BIN)/python -m ewa_texture_filter gen-osl-header --check
	EWA_BPY42_PYTHON=$(CURDIR)/$(VENV42)/bin/python \
	EWA_BPY52_PYTHON=$(if $(PYTHON313),$(CURDIR)/$(VENV52)/bin/python) \
	$(BIN)/python -m pytest -n 2 -q

extension: setup
	$(BIN)/python tools/build_extension.py $(if $(strip $(PLATFORMS)),--platforms $(PLATFORMS))

osl-header: setup
	$(BIN)/python -m ewa_texture_filter gen-osl-header

clean:
	rm -rf $(VENV) $(VENV42) $(VENV52) out build dist *.egg-info .pytest_cache .hypothesis
