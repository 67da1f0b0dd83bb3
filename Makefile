# ehss: every check a contributor runs is one target here.
# The targets set up their own virtual environment in .venv on first use.

PY      ?= python3
VENV    := .venv
VPY     := $(VENV)/bin/python
EHSS    := $(VENV)/bin/ehss
CONFIG  ?= examples/bench.toml
OUT     ?= build/gen
TARGET  ?= cortex-m4f

.PHONY: all venv system demo test fuzz test-fast bench golden generate verify firmware vcan vm-test clean

all: test

$(VENV)/.stamp: pyproject.toml
	$(PY) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -e '.[dev]'
	touch $@

venv: $(VENV)/.stamp

# The main job end to end, then its report; needs no system package beyond a C compiler: without
# the ARM cross toolchain the report's firmware section names what to install (make system).
demo: venv
	$(EHSS) demo --config $(CONFIG)
	$(EHSS) report $(CONFIG) --runs build/demo -o build/demo/report.html --force

# The Debian packages the tests need (compilers, ARM toolchain, qemu, can-utils): installed
# with apt-get where missing, a no-op when present.
system:
	bash tests/install_system_packages.sh

# Every tier: the layer contract, pytest on the host, then the real-SocketCAN tier in a qemu
# VM (tests/vm).
test: system venv
	$(VENV)/bin/lint-imports
	$(VPY) -m pytest -q
	EHSS_PY=$(abspath $(VPY)) bash tests/vm/run_vm_tier.sh

vm-test: system venv
	EHSS_PY=$(abspath $(VPY)) bash tests/vm/run_vm_tier.sh

test-fast: system venv
	$(VPY) -m pytest -q -m "not slow"

bench: venv
	$(EHSS) bench --config $(CONFIG)

# The libFuzzer harnesses of tests/fuzz, FUZZ_SECONDS each (60 by default: about 6 minutes);
# make test runs them for a few seconds each (tests/test_fuzz.py). Then the config property
# test with FUZZ_CONFIGS mutated configs and FUZZ_BUILT of them built, verified and simulated
# (make test: 10000 and 50).
FUZZ_SECONDS ?= 60
FUZZ_CONFIGS ?= 200000
FUZZ_BUILT ?= 200
fuzz: system venv
	$(VPY) -m tests.fuzz.run --seconds $(FUZZ_SECONDS)
	EHSS_CONFIG_FUZZ_N=$(FUZZ_CONFIGS) EHSS_CONFIG_FUZZ_BUILT=$(FUZZ_BUILT) $(VPY) -m pytest -q tests/test_config_property.py

# the golden generated files, and the plant's layout and parameter file headers from their
# definitions
golden: venv
	$(VPY) -m tests.refresh_golden
	$(VPY) -m ehss.hil.sim.plant_layout
	$(VPY) -m ehss.hil.native.params_file

generate: venv
	$(EHSS) generate $(CONFIG) -o $(OUT)

verify: venv
	$(EHSS) verify $(CONFIG)

firmware: venv
	$(EHSS) firmware --target $(TARGET) --config $(CONFIG)

# On an ordinary Linux host with CAN support (not on this project's build machines).
vcan:
	sudo modprobe vcan
	sudo ip link add dev vcan0 type vcan || true
	sudo ip link set vcan0 mtu 72
	sudo ip link set up vcan0

clean:
	rm -rf build .pytest_cache
