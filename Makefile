# The two commands of the README: `make demo` and `make test`.
# Both create .venv on first use and reuse it afterwards.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
BENCH_STAMP := $(VENV)/.bench-installed

.PHONY: demo test test-slow bench clean-venv architecture

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/accelcal demo --out out/demo

# One pytest worker per core (pytest-xdist), each test file on one worker (its module fixtures built once).
TEST_WORKERS ?= auto

test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile; rc=$$?; test $$rc -eq 0 -o $$rc -eq 5

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow

# The rooms of the code and the import arrows between them, measured from the source (README "Architecture";
# tests/test_layers.py checks the README's copy).
architecture: $(STAMP)
	$(BIN)/python -m accelcal.core.layers

# The benchmarks' peers: the `bench` extra (pip), and Debian's Chromium for view_screenshot.py,
# installed here when missing and this runs as root with apt-get; otherwise that benchmark's JSON
# says Chromium is missing and it exits 1, last of the loop.
$(BENCH_STAMP): $(STAMP) pyproject.toml constraints.txt
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[bench]'
	touch $(BENCH_STAMP)

bench: $(BENCH_STAMP)
	command -v chromium >/dev/null || ! command -v apt-get >/dev/null || test "$$(id -u)" != 0 || \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; } || \
	  echo "make bench: chromium could not be installed; view_screenshot.py will report it" >&2
	for b in benchmarks/*.py; do echo "== $$b"; $(BIN)/python $$b --json || exit 1; done

clean-venv:
	rm -rf $(VENV)
