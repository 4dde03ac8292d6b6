# SPDX-License-Identifier: GPL-3.0-or-later
# The two README commands, plus the pieces they are made of.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: setup demo test osl-header clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $@

setup: $(VENV)/.installed

demo: setup
	$(BIN)/python -m ewa_texture_filter demo -o out/demo

test: setup
	$(BIN)/python -m ewa_texture_filter gen-osl-header --check
	$(BIN)/python -m pytest -n 2 -q

osl-header: setup
	$(BIN)/python -m ewa_texture_filter gen-osl-header

clean:
	rm -rf $(VENV) out build dist *.egg-info .pytest_cache .hypothesis
