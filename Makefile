# The two commands:  make demo   (build the demo site and serve it on http://127.0.0.1:8000)
#                    make test   (install what is missing, then run every test)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
# command:debian-package pairs; a command already on PATH (however installed) is enough.
APT_NEEDS := chromium:chromium nginx:nginx gdalinfo:gdal-bin vips:libvips-tools wrk:wrk \
             node:nodejs npm:npm
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: demo test setup system web lint pytest nodetest bench clean wheel wheeltest

demo: setup web
	$(BIN)/rovermap demo $(ARGS)

test: system setup web lint pytest nodetest

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[test]"
	touch $@

# The front end, bundled by esbuild (web/build.mjs) into the package: src/rovermap/server/static
STATIC := src/rovermap/server/static/index.html
web: web/node_modules/.installed $(STATIC)

web/node_modules/.installed: web/package.json web/package-lock.json
	cd web && npm ci --no-audit --no-fund
	touch $@

$(STATIC): web/node_modules/.installed web/build.mjs web/index.html $(shell find web/src -type f)
	cd web && npm run --silent build

# The wheel (front end included: setup.py's build hook runs `npm run build`), then the same
# wheel installed in a fresh venv outside the clone and a browser test against that install.
WHEEL_TMP ?= /tmp/rovermap-wheeltest
wheel: setup
	$(BIN)/python -m build --outdir dist .

wheeltest: setup web
	rm -rf $(WHEEL_TMP) && mkdir -p $(WHEEL_TMP)
	$(BIN)/python -m build --wheel --outdir $(WHEEL_TMP)/dist .
	$(PYTHON) -m venv $(WHEEL_TMP)/venv
	$(WHEEL_TMP)/venv/bin/pip install -q $(WHEEL_TMP)/dist/*.whl
	ROVERMAP_INSTALLED=$(WHEEL_TMP)/venv/bin/rovermap $(BIN)/pytest -q -p no:cacheprovider tests/installed

# System packages the tests drive for real (Debian): Chromium for the browser tests, nginx
# for the deployment test, GDAL and libvips command-line tools for comparisons.
system:
	@missing=""; \
	for pair in $(APT_NEEDS); do \
	  command -v $${pair%%:*} >/dev/null 2>&1 || [ -x /usr/sbin/$${pair%%:*} ] || missing="$$missing $${pair#*:}"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing:$$missing"; \
	  $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing; \
	fi

lint: setup
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy src/rovermap

pytest: setup web
	$(BIN)/pytest -q

nodetest: web
	cd web && node --test spec/ && npm run --silent typecheck

# The fast inner loop (meant to stay under 2 minutes): lint, the node tests and the Python tests
# that need neither a browser nor minutes; `make test` runs everything.
.PHONY: test-fast
test-fast: setup web/node_modules/.installed
	$(BIN)/ruff check src tests benchmarks
	cd web && node --test spec/
	$(BIN)/pytest -q -p no:cacheprovider -m "not browser and not slow"

bench: setup web
	for b in benchmarks/*.py; do echo "== $$b"; $(BIN)/python $$b --quick || exit 1; done

clean:
	rm -rf rovermap-data .pytest_cache dist build src/rovermap/server/static
