# Microbake: `make run` and `make test` work on a fresh Debian machine with nothing prepared.
# They install the Debian packages they need (apt-get, only when missing), create .venv,
# install the Python dependencies and build the native extension, then run.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
SHARED := ../shared
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# Build the extension and the native tools with -Werror under CI.
WERROR := $(if $(CI),ON,OFF)

BUILD_PACKAGES := cmake g++ make ninja-build
TEST_PACKAGES := clang-14 libclang-rt-14-dev redis-server curl

.PHONY: run test lint lint-types format fuzz fuzz-mutations native-tools clean system-deps system-test-deps python-deps \
  node-deps

# The service in its embedded default: API + supervised worker, SQLite, blobs and a
# filesystem broker under ./microbake-data. HOST / PORT / DATA_DIR override.
HOST ?= 127.0.0.1
PORT ?= 8000
DATA_DIR ?= ./microbake-data
run: python-deps
	$(BIN)/microbake serve --host $(HOST) --port $(PORT) --data-dir $(DATA_DIR)

test: python-deps system-test-deps node-deps lint
	MICROBAKE_WERROR=$(WERROR) $(BIN)/python -m pytest

lint: python-deps
	$(BIN)/ruff check api service worker native/python tests bench
	$(BIN)/ruff format --check api service worker native/python tests bench
	$(MAKE) -s lint-types
	$(BIN)/clang-format --dry-run --Werror native/include/microbake/*.h native/src/*.cpp native/src/*.h \
	  native/binding/*.cpp native/binding/*.h native/tools/*.cpp native/fuzz/*.cpp bench/native/*.cpp

# mypy on the package as installed: links that mirror the wheel.packages mapping.
lint-types: python-deps
	rm -rf build/typecheck && mkdir -p build/typecheck/microbake
	ln -s $(CURDIR)/native/python/microbake/* build/typecheck/microbake/
	ln -s $(CURDIR)/api build/typecheck/microbake/api
	ln -s $(CURDIR)/service build/typecheck/microbake/service
	ln -s $(CURDIR)/worker build/typecheck/microbake/worker
	$(BIN)/mypy

format: python-deps
	$(BIN)/ruff format api service worker native/python tests bench
	$(BIN)/ruff check --fix api service worker native/python tests bench
	$(BIN)/clang-format -i native/include/microbake/*.h native/src/*.cpp native/src/*.h native/binding/*.cpp native/binding/*.h \
	  native/tools/*.cpp native/fuzz/*.cpp bench/native/*.cpp

# 10^6 random byte mutations of the valid vectors through the sanitizer build (not in CI).
fuzz-mutations: native-tools
	bash native/fuzz/run_mutations.sh 1000000

# libFuzzer on the parser for FUZZ_SECONDS (default 300), corpus in build/fuzz-corpus.
fuzz: system-test-deps
	bash native/fuzz/run_libfuzzer.sh $${FUZZ_SECONDS:-300}

native-tools: system-deps
	cmake -S native -B build/asan -G Ninja -DCMAKE_BUILD_TYPE=Debug -DMICROBAKE_PYTHON=OFF \
	  -DMICROBAKE_TOOLS=ON -DMICROBAKE_SANITIZE=ON -DMICROBAKE_WERROR=$(WERROR)
	cmake --build build/asan

system-deps:
	@missing=""; for p in $(BUILD_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	$(PYTHON) -c 'import ensurepip, venv' 2>/dev/null || missing="$$missing python3-venv"; \
	$(PYTHON) -c 'import os, sysconfig; assert os.path.exists(sysconfig.get_paths()["include"] + "/Python.h")' \
	  2>/dev/null || missing="$$missing python3-dev"; \
	if [ -n "$$missing" ]; then echo "installing Debian packages:$$missing"; \
	  $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing; fi

system-test-deps: system-deps
	@missing=""; for p in $(TEST_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then echo "installing Debian packages:$$missing"; \
	  $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing; fi

# Khronos glTF-Validator for the tests (tests/gltf_validator.py runs it under Node): npm ci
# from the committed lock file into tools/gltf-validator/node_modules, only when that is
# missing or older than the lock (so the tests need no network once it is installed).
GLTF_VALIDATOR := tools/gltf-validator
node-deps: $(GLTF_VALIDATOR)/node_modules/.installed
$(GLTF_VALIDATOR)/node_modules/.installed: $(GLTF_VALIDATOR)/package.json $(GLTF_VALIDATOR)/package-lock.json
	@if ! command -v node >/dev/null || ! command -v npm >/dev/null; then echo "installing Debian packages: nodejs npm"; \
	  $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq nodejs npm; fi
	cd $(GLTF_VALIDATOR) && npm ci --no-audit --no-fund --ignore-scripts --loglevel=error
	touch $@

# The editable install rebuilds the extension when native/ changed since the last build.
python-deps: system-deps $(VENV)/.installed
# The editable install maps the Python files it saw: a new or removed module needs a
# reinstall, an edited one does not. So the install depends on the list of Python files
# (rewritten only when it changes), not on their contents.
PY_FILES := build/python-files.txt
$(shell mkdir -p build && find api service worker native/python \( -name '*.py' -o -name '*.pyi' \) | LC_ALL=C sort \
  > $(PY_FILES).new && (cmp -s $(PY_FILES).new $(PY_FILES) || mv $(PY_FILES).new $(PY_FILES)); rm -f $(PY_FILES).new)
$(VENV)/.installed: pyproject.toml $(PY_FILES) \
  $(shell find native -name '*.cpp' -o -name '*.h' -o -name CMakeLists.txt 2>/dev/null)
	[ -x $(BIN)/python ] || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q "scikit-build-core>=0.10" "nanobind>=2.4"
	$(BIN)/python -m pip install -q --no-build-isolation \
	  -Ccmake.define.MICROBAKE_WERROR=$(WERROR) -e ".[dev]"
	touch $@

clean:
	rm -rf build $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
