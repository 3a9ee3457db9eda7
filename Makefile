# Two commands do the whole set-up on a fresh machine (python3 >= 3.11, gcc, make):
#   make derive   # venv + install + derive/generate the default arm (or ARM=..., a URDF with TIP=link [NAME=arm])
#   make test     # venv + install + check-generated + the whole test suite
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
ARM    ?= arms/tachi_dd3.toml
DEFAULT_ARM := arms/tachi_dd3.toml
# Test workers (pytest-xdist): both cores of the reference machine. --dist loadscope keeps
# a module's tests on one worker, so its module-scoped fixtures (generated and compiled
# arms) are built once, not once per worker; --no-loadscope-reorder keeps the order of
# tests/conftest.py LONG_MODULES (the longest modules first). Arms and C libraries that
# several modules or both workers need are derived and built once per run
# (tests/gencache.py).
JOBS   ?= 2
XDIST  := -n $(JOBS) --dist loadscope --no-loadscope-reorder

# ARM, TIP, NAME, GENERATED, LOGS and OUT reach the commands through the environment ("$$ARM"),
# never pasted into a shell line: a value with ", $, ` or ; is a file name, not a command.
# `override X := $(value X)` keeps make itself from expanding a $(...) inside a value.
SAFE_VARS := ARM TIP NAME GENERATED LOGS OUT
ARM_ORIGIN := $(origin ARM)
$(foreach v,$(SAFE_VARS),$(eval override $(v) := $$(value $(v))))
export $(SAFE_VARS)

.PHONY: all derive derive-symbolic check-generated test test-all bench bench-urdf bench-identification identify excite experiments embedded embedded-results clean venv

all: derive

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -e '.[dev,mujoco,can]'
	@touch $@

venv: $(STAMP)

# Any path works, ARM="my arms/a b.toml" too (the values come from the environment).
# GENERATED=DIR writes DIR/<arm>/ instead of generated/<arm>/; NAME=arm names a URDF's arm
# (the module, folder and C prefix; an arm file names itself in [arm] name).
DERIVE_OPTS = $(if $(value TIP), --tip "$$TIP")$(if $(value NAME), --name "$$NAME")$(if $(value GENERATED), --out "$$GENERATED")
derive: $(STAMP)
	"$(PY)" -m derive "$$ARM"$(DERIVE_OPTS)

derive-symbolic: $(STAMP)
	"$(PY)" -m derive --symbolic-params "$$ARM"$(DERIVE_OPTS)

check-generated: $(STAMP)
	"$(PY)" -m derive --check "$(DEFAULT_ARM)"

# make test: what CI runs (<= 5 min on 2 idle cores); make test-all adds the exhaustive
# sweeps (tests marked `exhaustive`, property tests at their full example counts:
# tests/sweeps.py); run it before every stop.
test: $(STAMP) check-generated
	$(PY) -m pytest -q $(XDIST) --durations=10 -m "not exhaustive" tests

test-all: $(STAMP) check-generated
	TACHI_TEST_ALL=1 $(PY) -m pytest -q $(XDIST) --durations=10 tests

bench: $(STAMP)
	$(PY) -m pip install -q --disable-pip-version-check -e '.[bench]' 'matplotlib>=3.7'
	$(PY) bench/run.py    # bench/results.md, results.json, scaling.png (tachi_dd3, UR5, Panda, n = 1..12)
	$(PY) bench/pose_eq8.py  # + the 6-D eq. 8 row (pose space) in bench/results.md / .json
	$(PY) bench/runtime_step.py
	$(PY) bench/cbackend.py  # bench/cbackend_results.md: the C backend from Python vs Pinocchio-Python
	$(PY) bench/cstep_timing.py  # bench/cstep_results.md: the engine="c" step against its foreign-call floor
	$(PY) bench/loop_timing.py

# Every URDF of the example-robot-data 6.0.0 wheel (pip download into ~/.cache/tachi-erd),
# up to three tips each, against Pinocchio on the same file: bench/urdf_sweep.md (~5 min).
bench-urdf: $(STAMP)
	$(PY) bench/urdf_sweep.py

bench-identification: $(STAMP)
	$(PY) bench/identification.py --seeds 10
	$(PY) bench/identification_coverage.py --seeds 4

# ARM has a default for derive; identify needs it given explicitly (the prior is the user's).
identify: $(STAMP)
	@test -n "$$LOGS" -a -n "$$OUT" -a "$(ARM_ORIGIN)" != "file" || { echo "usage: make identify LOGS=<manifest.toml> ARM=<prior.toml> OUT=<arm.toml> [TIP=link]" >&2; exit 2; }
	"$(PY)" -m derive.identification --logs "$$LOGS" --arm "$$ARM"$(if $(TIP), --tip "$(TIP)") --out "$$OUT"

# An excitation trajectory for whole-arm identification (docs/identification.md).
excite: $(STAMP)
	@test -n "$(OUT)" -a "$(origin ARM)" != "file" || { echo "usage: make excite ARM=<arm.toml|robot.urdf> [TIP=link] OUT=<traj.csv>" >&2; exit 2; }
	"$(PY)" -m derive.identification excite --arm "$(ARM)"$(if $(TIP), --tip "$(TIP)") --out "$(OUT)"

experiments: $(STAMP)
	$(PY) -m pip install -q --disable-pip-version-check -e '.[experiments]'
	$(PY) -m sim.experiments --out experiments_out --results docs/results.json --animate   # about 30 min (8-11: ~23)
	cp experiments_out/*.png experiments_out/*.gif docs/figures/

# The float control step on a Cortex-M4F: installs gcc-arm-none-eabi, libnewlib-arm-none-eabi
# and qemu-system-arm when missing (fails, never skips, if it cannot), cross-compiles, runs the
# golden trace on QEMU mps2-an386 and writes embedded/build/results.{md,json} (see
# docs/embedded.md); exits 1 if a target is missed. The committed embedded/results.{md,json}
# change only through `make embedded-results` (the same run, written there).
embedded: $(STAMP)
	bash embedded/install_tools.sh
	$(PY) embedded/run.py

embedded-results: $(STAMP)
	bash embedded/install_tools.sh
	$(PY) embedded/run.py --out embedded/results.md

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
