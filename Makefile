# reactive-nav: every target sets itself up first, so each works on a fresh clone.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# the exact versions the tests and figures were obtained with (make lock refreshes it); the
# pyproject keeps ranges, for installing the package into an environment of one's own
LOCK   := requirements.lock
# the view's tests run the Foxglove WebSocket protocol's own client library under node
FOXGLOVE_CLIENT := tests/foxglove_client
NODE_STAMP := $(FOXGLOVE_CLIENT)/node_modules/.installed
OUT    ?= out
export MUJOCO_GL ?= egl

.PHONY: setup lock test demo bench lint clean

setup: $(STAMP)

$(STAMP): pyproject.toml $(LOCK)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r $(LOCK)
	$(PY) -m pip install --quiet --no-deps -e .
	touch $(STAMP)

# the newest versions within the pyproject's ranges, for every platform and Python >= 3.11
lock:
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet uv
	$(VENV)/bin/uv pip compile pyproject.toml --extra test --universal --python-version 3.11 \
		--upgrade -o $(LOCK)

$(NODE_STAMP): $(FOXGLOVE_CLIENT)/package-lock.json
	npm ci --prefix $(FOXGLOVE_CLIENT) --no-audit --no-fund --loglevel=error
	touch $(NODE_STAMP)

test: setup $(NODE_STAMP)
	$(PY) -m pytest -n 2 --dist loadgroup

demo: setup
	$(VENV)/bin/reactive-nav demo --out $(OUT)/demo

bench: setup
	$(VENV)/bin/reactive-nav bench --json $(OUT)/bench.json

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .ruff_cache .hypothesis $(FOXGLOVE_CLIENT)/node_modules
