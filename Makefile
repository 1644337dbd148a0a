# The three commands of the README: `make demo`, `make test` and `make real`.
# Each creates .venv on first use and reuses it afterwards.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
BENCH_STAMP := $(VENV)/.bench-installed

.PHONY: demo test test-slow bench clean-venv architecture real

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/accelcal demo --out out/demo

# A real car through the same path (README "A real drive"): the comma2k19 minute shipped in tests/data
# imported, calibrated against the fused pose (5 blocked folds), replayed by the simulator's twin with the
# windshield-phone vibration (the phone's output is not low-passed below its Nyquist: filter off) and compared
# band by band on the half of the minute the vibration profile was not fitted on. tests/test_make_real.py runs it.
SEGMENT  ?= tests/data/comma2k19/b0c9d2329ad1606b_2018-08-02--08-34-47/40
REAL_OUT ?= out/real
PHONE    := --set vibration.enabled=true --set vibration.profile=windshield-phone --set filter.enabled=false

real: $(STAMP)
	mkdir -p $(REAL_OUT)
	$(BIN)/accelcal import $(SEGMENT) --format comma2k19 --out $(REAL_OUT)/real.parquet --force
	$(BIN)/accelcal calibrate $(REAL_OUT)/real.parquet --reference pose --fit-band 0,2 --trainer lm,fir,linear
	$(BIN)/accelcal twin $(REAL_OUT)/real.parquet --sensor consumer $(PHONE) --out $(REAL_OUT)/twin.parquet --force
	$(BIN)/accelcal compare $(REAL_OUT)/real.parquet $(REAL_OUT)/twin.parquet --window 30: --plot $(REAL_OUT)/compare.png --force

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
