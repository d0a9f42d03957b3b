# Every target works on a fresh machine: it creates the virtual environment first.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed
RUNTIME = $(VENV)/.installed-runtime
SAMPLE ?= samples/cally/cally.mm3d
OUT    ?= out

.PHONY: install test demo lint bench tools clean fuzz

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

# Long fuzzing campaigns (CI runs a fixed short one in tests/test_fuzz.py): every reader
# with random seeds, then coverage-guided atheris runs of the MM3D and glTF readers.
FUZZ_CASES ?= 3000
FUZZ_TIME  ?= 300
fuzz: install
	$(BIN)/pip install --quiet -e '.[fuzz]'
	$(BIN)/python fuzz/campaign.py --seed $$(date +%s) --cases $(FUZZ_CASES)
	$(BIN)/python fuzz/atheris_readers.py mm3d -max_total_time=$(FUZZ_TIME)
	$(BIN)/python fuzz/atheris_readers.py gltf -max_total_time=$(FUZZ_TIME)

clean:
	rm -rf $(VENV) .cache .pytest_cache $(OUT)
