# The two commands:  make demo   (build the demo site and serve it on http://127.0.0.1:8000)
#                    make test   (install what is missing, then run every test)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
# command:debian-package pairs; a command already on PATH (however installed) is enough.
APT_NEEDS := chromium:chromium nginx:nginx gdalinfo:gdal-bin vips:libvips-tools wrk:wrk \
             node:nodejs npm:npm
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: demo test setup system web lint pytest nodetest bench clean

demo: setup web
	$(BIN)/rovermap demo $(ARGS)

test: system setup web lint pytest nodetest

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[test]"
	touch $@

web: web/node_modules/.installed

web/node_modules/.installed: web/package.json web/package-lock.json
	cd web && npm ci --no-audit --no-fund
	touch $@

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

pytest: setup web
	$(BIN)/pytest -q

nodetest: web
	cd web && node --test spec/ && npm run --silent typecheck

bench: setup web
	for b in benchmarks/*.py; do echo "== $$b"; $(BIN)/python $$b --quick || exit 1; done

clean:
	rm -rf rovermap-data .pytest_cache
