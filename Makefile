# Two commands set everything up: `make demo` and `make test` build .venv when it is missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-$(shell cat requirements.lock pyproject.toml | cksum | cut -d' ' -f1)
RAY_STAMP := $(VENV)/.ray-$(shell cat requirements-ray.lock | cksum | cut -d' ' -f1)

.PHONY: demo test test-slow bench lock clean

$(STAMP): requirements.lock pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.lock
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	rm -rf *.egg-info build  # left beside the sources, a stale one would shadow the venv's entry points
	rm -f $(VENV)/.installed-* && touch $@

# Ray (duel tournament --backend ray) is an extra: the tests of that backend need it, the demo does not.
$(RAY_STAMP): $(STAMP) requirements-ray.lock
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements-ray.lock
	rm -f $(VENV)/.ray-* && touch $@

# A short round robin of the flagship and the shipped opponents on the paper's three scenarios; records the
# pg_option game most worth watching, with its option timeline.
DEMO_AGENTS := pg_option,pursuit,scripted,evade,random
demo: $(STAMP)
	@mkdir -p runs && rm -rf runs/demo  # a fresh run: a kept folder would resume games played by older code
	$(VENV)/bin/duel tournament --agents $(DEMO_AGENTS) --games 2 --workers 2 --out runs/demo --highlight pg_option
	@echo "(duel lives in $(VENV)/bin: 'source $(VENV)/bin/activate' puts it on your PATH)"

# The linter first: it takes seconds, and a finding fails the run as a test would. The suite runs on two
# processes, as many as CI has cores (not -n auto: a bigger machine would start more, and the tests start
# workers of their own), each test file in one of them (--dist loadfile: a file's module fixtures are built
# once, and its tests share what they write); the end-to-end cases marked slow are test-slow's.
PYTEST := CI=true $(PY) -m pytest -n 2 --dist loadfile
test: $(RAY_STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(PYTEST) -m "not slow"

# pytest's exit 5 (no test is marked slow) is not a failure.
test-slow: $(RAY_STAMP)
	$(PYTEST) -m slow || test $$? -eq 5

bench: $(STAMP)
	$(PY) benchmarks/run.py

# Re-pin every transitive dependency after changing pyproject.toml.
lock:
	rm -rf /tmp/duel-lock && $(PYTHON) -m venv /tmp/duel-lock
	/tmp/duel-lock/bin/pip install --quiet -e '.[train,dev]'
	/tmp/duel-lock/bin/pip freeze --exclude-editable | grep -v '^-e' | sed 's/+[a-z0-9.]*$$//' > requirements.lock  # no local labels: PyPI serves none
	/tmp/duel-lock/bin/pip install --quiet -e '.[ray]'
	/tmp/duel-lock/bin/pip freeze --exclude-editable | grep -v '^-e' | sed 's/+[a-z0-9.]*$$//' | grep -v -x -F -f requirements.lock > requirements-ray.lock
	rm -rf *.egg-info  # a stale one beside the sources would shadow the venv's entry points

clean:
	rm -rf $(VENV)
