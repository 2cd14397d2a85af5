# asis: `make demo` opens the viewer on the example building, `make test` runs every test.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
DEMO := examples/demo-project

.PHONY: setup system demo test bench lint clean

setup: system $(STAMP)

# System libraries the wheels load but do not ship: libusb for open3d, cairo for cairosvg (SVG sign
# graphics), Chromium for the browser tests.
system:
	@missing=""; \
	ldconfig -p | grep -q 'libusb-1.0.so.0' || missing="$$missing libusb-1.0-0"; \
	ldconfig -p | grep -q 'libcairo.so.2' || missing="$$missing libcairo2"; \
	[ -x /usr/bin/chromium ] || missing="$$missing chromium"; \
	if [ -n "$$missing" ]; then \
		echo "installing system packages:$$missing"; \
		$(SUDO) apt-get update -q && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -q $$missing; \
	fi

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q -e '.[test]'
	touch $(STAMP)

demo: setup
	$(BIN)/asis demo $(DEMO)

test: setup
	$(BIN)/pytest -q

bench: setup
	$(BIN)/python -m benchmarks

lint: setup
	$(BIN)/ruff check app pipeline examples tests benchmarks
	$(BIN)/mypy

clean:
	rm -rf $(VENV) $(DEMO)
