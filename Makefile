# Coastal Swell — make demo | make test (both set up what they need)
SHELL := /bin/bash
VENV311 := .venv
VENV313 := .venv-py313
PY := $(VENV311)/bin/python
PY313 := $(VENV313)/bin/python
ZIP_STAMP := dist/.built

.PHONY: setup extension test test-core test-blender demo bench fuzz lint clean

setup: $(VENV311)/.installed $(VENV313)/.installed

$(VENV311)/.installed: requirements/py311.txt requirements/runtime.txt requirements/dev.txt
	@PYBIN=$$(tools/find_python.sh 3.11) && rm -rf $(VENV311) && $$PYBIN -m venv $(VENV311)
	$(VENV311)/bin/pip install -q --upgrade pip
	cd requirements && ../$(VENV311)/bin/pip install -q -r py311.txt
	touch $@

$(VENV313)/.installed: requirements/py313.txt requirements/runtime.txt requirements/dev.txt
	@PYBIN=$$(tools/find_python.sh 3.13) && rm -rf $(VENV313) && $$PYBIN -m venv $(VENV313)
	$(VENV313)/bin/pip install -q --upgrade pip
	cd requirements && ../$(VENV313)/bin/pip install -q -r py313.txt
	touch $@

extension: $(VENV311)/.installed
	$(PY) tools/build_extension.py
	touch $(ZIP_STAMP)

$(ZIP_STAMP): $(VENV311)/.installed blender_manifest.toml requirements/runtime.txt $(shell find __init__.py swell_addon blender operators ui -name '*.py')
	$(PY) tools/build_extension.py
	touch $@

test-core: $(VENV311)/.installed
	$(PY) -m pytest tests/core -q

test-blender: setup $(ZIP_STAMP)
	$(PY) -m pytest tests/blender -q
	$(PY313) -m pytest tests/blender -q -m "not core_on_corpus"

# the core tests (no Blender, no corpus, ~3 minutes) run beside the 4.5 line's Blender tests, their report
# printed after; the 5.3 line runs after both, once the corpus is baked (both lines read it)
test: setup $(ZIP_STAMP)
	$(PY) -m ruff check .
	@mkdir -p build
	$(PY) -m pytest tests/core -q > build/core-tests.log 2>&1 & core=$$!; \
	$(PY) -m pytest tests/blender -q; blender=$$?; \
	wait $$core; status=$$?; echo "tests/core:"; cat build/core-tests.log; \
	test $$blender -eq 0 && test $$status -eq 0
	$(PY313) -m pytest tests/blender -q -m "not core_on_corpus"

demo: $(VENV311)/.installed $(ZIP_STAMP)
	$(PY) tools/demo.py

# every table of bench/RESULTS.md: the core stages and the Blender shot on both Blender lines, the real seas
bench: setup $(ZIP_STAMP) build/corpus/.made
	$(PY) bench/run.py --json --blender
	$(PY313) bench/run.py --json --blender
	$(PY) bench/corpus.py --json

build/corpus/.made: $(VENV311)/.installed tools/ocean_corpus.py
	$(PY) tools/ocean_corpus.py build/corpus
	touch $@

fuzz: $(VENV311)/.installed
	SWELL_FUZZ_EXAMPLES=5000 $(PY) -m pytest tests/core/test_fuzz.py -q

lint: $(VENV311)/.installed
	$(PY) -m ruff check .

clean:
	rm -rf build dist demo .pytest_cache
