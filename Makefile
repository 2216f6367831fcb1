# Two entry points on a fresh machine: `make reproduce` (the study) and `make test`.
# Each creates .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
OUT ?= results

.PHONY: reproduce test lint bench clean

$(BIN)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e '.[all]'
	touch $@

reproduce: $(BIN)/.installed
	$(BIN)/mjhop reproduce --out $(OUT)

# One test worker per core (pytest-xdist): the tests are independent and most run on one core.
test: $(BIN)/.installed
	$(BIN)/ruff check . && $(BIN)/ruff format --check .
	$(BIN)/pytest -q -n auto

lint: $(BIN)/.installed
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

bench: $(BIN)/.installed
	$(BIN)/python tools/bench_reproduce.py

clean:
	rm -rf $(VENV) $(OUT)
