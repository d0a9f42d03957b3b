# Every target works on a fresh machine: it creates the virtual environment first.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed
RUNTIME = $(VENV)/.installed-runtime
SAMPLE ?= samples/cally/cally.mm3d
OUT    ?= out

.PHONY: install test demo lint bench tools clean

# The package and its runtime dependencies only (what `make demo` needs) ...
$(RUNTIME): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e .
	touch $(RUNTIME)

# ... plus the development tools and the optional extras the tests exercise.
$(STAMP): $(RUNTIME)
	$(BIN)/pip install --quiet -e '.[dev,preview,draco,meshopt,dask]'
	touch $(STAMP)

install: $(STAMP)

# External tools the interop and validation tests use: Maverick Model 3D and the
# Khronos glTF validator.
tools:
	bash .ci/install-tools

demo: $(RUNTIME)
	$(BIN)/mm3d2x info $(SAMPLE)
	mkdir -p $(OUT)
	$(BIN)/mm3d2x $(SAMPLE) $(OUT)/cally.glb
	$(BIN)/mm3d2x $(SAMPLE) $(OUT)/cally.usdz
	$(BIN)/mm3d2x samples/faerie/faerie.mm3d $(OUT)/faerie.glb
	@echo "wrote: $$(ls $(OUT))"

test: install tools
	$(BIN)/python -m pytest -q

lint: install
	$(BIN)/ruff check mm3d2x tests benchmarks
	$(BIN)/mypy

bench: install
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) .cache .pytest_cache $(OUT)
