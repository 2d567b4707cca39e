# The README's two commands: `make run` and `make test`. Both create .venv if needed.
# .venv is made from the system's Python (/usr/bin/python3) when it is 3.11 or newer and
# can make a venv, else from python3 on the PATH; `make PYTHON=...` chooses another. A
# distribution builds its Python with profile-guided and link-time optimisation, a build
# from source (pyenv's, by default) without: on this project's runs Debian's goes 1.3 to
# 1.4 times as fast, the same runs bit for bit (docs/native.md, "The interpreter"). A
# .venv made before keeps its interpreter until `make clean`, and make says so.
SYSTEM_PYTHON := /usr/bin/python3
PYTHON ?= $(shell $(SYSTEM_PYTHON) -c 'import sys, ensurepip; sys.exit(sys.version_info < (3, 11))' \
	>/dev/null 2>&1 && echo $(SYSTEM_PYTHON) || echo python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

# a .venv made from another interpreter than $(PYTHON) is kept (it may hold packages of
# the user's own): a note says which, and how to make it again
ifneq ($(filter-out clean,$(or $(MAKECMDGOALS),run)),)
VENV_PYTHON := $(shell test -x $(BIN)/python && $(BIN)/python -c 'import sys; print(sys._base_executable)' 2>/dev/null)
WANT_PYTHON := $(shell $(PYTHON) -c 'import sys; print(sys.executable)' 2>/dev/null)
ifneq ($(VENV_PYTHON),)
ifneq ($(shell test "$(VENV_PYTHON)" -ef "$(WANT_PYTHON)" && echo same),same)
$(info note: $(VENV) runs $(VENV_PYTHON), not $(or $(WANT_PYTHON),$(PYTHON)): `make clean` and make again to make it from the latter (docs/native.md, "The interpreter"))
endif
endif
endif

.PHONY: run test test-slow test-all bench figures mutation native clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,native]'
	touch $(STAMP)

# the compiled hot path (docs/native.md): rebuilt when a source changes; without a C
# compiler it is skipped with a note, and runs use the Python source (the same runs)
NATIVE  := build/native/manifest.json
SOURCES := $(shell find mrowa firmware bus plant host tools -name '*.py' -not -path '*/__pycache__/*')

$(NATIVE): $(STAMP) $(SOURCES)
	$(BIN)/python -m mrowa.tools.native_build

native: $(NATIVE)

run: $(STAMP) $(NATIVE)
	$(BIN)/mrowa run

test: $(STAMP) $(NATIVE)
	$(BIN)/python -m pytest

# the long tier (`-m slow`): what does not fit the suite's 5 minutes; CI runs it after `make test`
test-slow: $(STAMP) $(NATIVE)
	$(BIN)/python -m pytest -m slow

test-all: $(STAMP) $(NATIVE)
	$(BIN)/python -m pytest -m ''

# the docs' figure blocks re-made by the code that makes them (tools/figures.py)
figures: $(STAMP) $(NATIVE)
	$(BIN)/python -m mrowa.tools.figures

bench: $(STAMP) $(NATIVE)
	$(BIN)/python -m benchmarks

# the conformance suite's mutation score (docs/conformance.md); long, one worker, not in `make test`
$(VENV)/.installed-mutation: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,native,mutation]'
	touch $@

mutation: $(VENV)/.installed-mutation
	$(BIN)/python -m mrowa.tools.mutation

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .hypothesis
