# Set-up and main jobs. Each target creates .venv if missing and installs the package
# with its pinned dependencies first, so `make demo` and `make test` work on a fresh machine.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench lint clean-venv

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]' -c constraints.txt
	# bytecode of the editable package, as pip writes it for a regular install: where the
	# environment sets PYTHONDONTWRITEBYTECODE, each command would compile it again otherwise
	$(BIN)/python -m compileall -q pipeline
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/pipeline run sample_logs/static-900s-faults.bin -o demo_out \
		--session sample_logs/test-stand.session.toml --overwrite

test: $(STAMP)
	$(BIN)/ruff check pipeline tests benchmarks scripts
	$(BIN)/mypy
	$(BIN)/python -m pytest

bench: $(STAMP)
	for b in benchmarks/[!_]*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

# mypy's files and settings: [tool.mypy] in pyproject.toml (pipeline/, clean)
lint: $(STAMP)
	$(BIN)/ruff check pipeline tests benchmarks scripts
	$(BIN)/mypy

clean-venv:
	rm -rf $(VENV)
