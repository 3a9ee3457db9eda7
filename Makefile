# Two commands do the whole set-up on a fresh machine (python3 >= 3.11, gcc, make):
#   make derive   # venv + install + derive/generate the default arm (or ARM=..., a URDF with TIP=link)
#   make test     # venv + install + check-generated + the whole test suite
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
ARM    ?= arms/tachi_dd3.toml
DEFAULT_ARM := arms/tachi_dd3.toml

.PHONY: all derive derive-symbolic check-generated test bench bench-identification identify excite experiments embedded clean venv

all: derive

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -e '.[dev]'
	@touch $@

venv: $(STAMP)

# Paths are quoted, so ARM="my arms/a b.toml" works (a path with " or $ does not).
# GENERATED=DIR writes DIR/<arm>/ instead of generated/<arm>/.
derive: $(STAMP)
	"$(PY)" -m derive "$(ARM)"$(if $(TIP), --tip "$(TIP)")$(if $(GENERATED), --out "$(GENERATED)")

derive-symbolic: $(STAMP)
	"$(PY)" -m derive --symbolic-params "$(ARM)"$(if $(TIP), --tip "$(TIP)")$(if $(GENERATED), --out "$(GENERATED)")

check-generated: $(STAMP)
	"$(PY)" -m derive --check "$(DEFAULT_ARM)"

test: $(STAMP) check-generated
	$(PY) -m pytest -q tests

bench: $(STAMP)
	$(PY) -m pip install -q --disable-pip-version-check -e '.[bench]' 'matplotlib>=3.7'
	$(PY) bench/run.py    # bench/results.md, results.json, scaling.png (tachi_dd3, UR5, Panda, n = 1..12)
	$(PY) bench/runtime_step.py
	$(PY) bench/loop_timing.py

bench-identification: $(STAMP)
	$(PY) bench/identification.py --seeds 10
	$(PY) bench/identification_coverage.py --seeds 4

# ARM has a default for derive; identify needs it given explicitly (the prior is the user's).
identify: $(STAMP)
	@test -n "$(LOGS)" -a -n "$(OUT)" -a "$(origin ARM)" != "file" || { echo "usage: make identify LOGS=<manifest.toml> ARM=<prior.toml> OUT=<arm.toml>" >&2; exit 2; }
	"$(PY)" -m derive.identification --logs "$(LOGS)" --arm "$(ARM)" --out "$(OUT)"

# An excitation trajectory for whole-arm identification (docs/identification.md).
excite: $(STAMP)
	@test -n "$(OUT)" -a "$(origin ARM)" != "file" || { echo "usage: make excite ARM=<arm.toml|robot.urdf> [TIP=link] OUT=<traj.csv>" >&2; exit 2; }
	"$(PY)" -m derive.identification excite --arm "$(ARM)"$(if $(TIP), --tip "$(TIP)") --out "$(OUT)"

experiments: $(STAMP)
	$(PY) -m pip install -q --disable-pip-version-check -e '.[experiments]'
	$(PY) -m sim.experiments --out experiments_out --results docs/results.json   # about 6 min
	cp experiments_out/*.png docs/figures/

# The float control step on a Cortex-M4F: installs gcc-arm-none-eabi, libnewlib-arm-none-eabi
# and qemu-system-arm when missing (fails, never skips, if it cannot), cross-compiles, runs the
# golden trace on QEMU mps2-an386 and writes embedded/results.md (see README, "Embedded").
embedded: $(STAMP)
	bash embedded/install_tools.sh
	$(PY) embedded/run.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
