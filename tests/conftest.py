"""Shared fixtures for the pipeline verification tests.

Fixture names start with `gen_` (other test modules share this conftest).
Everything here is lazy: code is generated and compiled only for the
variants a test asks for, once per session, into a session tmp dir:

  gen_builds.get("tachi_dd3")      the default arm, parameters baked in
  gen_builds.get("offset_dd3")     the second example arm
  gen_builds.get("tachi_dd3_sym")  the default arm, --symbolic-params

Each `GenBuild` holds the generated files, the generated Python module
(imported by path), the generated C compiled with the strict flags into a
shared library and called through ctypes, and the function signatures parsed
from the generated header.
"""
from __future__ import annotations

import ctypes
import importlib.util
import os
import re
import shutil
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from derive.backends.cflags import C_FLAGS  # noqa: E402  (the one definition)
import gencache  # noqa: E402  (tests/gencache.py: derive and compile once per run)

GEN_ARMS = {"tachi_dd3": ROOT / "arms" / "tachi_dd3.toml",
            "offset_dd3": ROOT / "arms" / "offset_dd3.toml"}
# variant -> (arm key, symbolic)
GEN_VARIANTS = {"tachi_dd3": ("tachi_dd3", False), "offset_dd3": ("offset_dd3", False),
                "tachi_dd3_sym": ("tachi_dd3", True)}
# The tests compile their throw-away arms at -O0: the numbers are the same (no -ffast-math,
# no FMA contraction on the baseline target) and a 7-joint arm compiles in a tenth of the
# time of -O2. The library `make derive` builds for the checkout's default arm stays -O2
# (derive/cbuild.py keeps a library built at a higher level), and the bench measures -O2.
TEST_OPT = "-O0"
os.environ.setdefault("TACHI_CBUILD_OPT", TEST_OPT)    # also for the CLIs the tests run
# The derive CLI runs of the tests build the ctypes library, not the CPython extension too
# (derive.cextbuild.EXT_ENV; tests/test_c_extension.py builds and tests it).
os.environ.setdefault("TACHI_CBUILD_EXT", "0")
GEN_CFLAGS = [*C_FLAGS, TEST_OPT]   # the one definition of the warnings: derive/backends/cflags.py

_SIG_RE = re.compile(r"^(?:void|int) (\w+)\((.*)\);$", re.M)
_PARAM_RE = re.compile(r"^(const )?(?:double|[A-Z0-9_]+_REAL) (\w+)\[(?:[A-Z0-9_]+_AT_LEAST\()?(\d+)\)?\]$")


@dataclass
class Signature:
    name: str                        # generated name without the module prefix
    inputs: list                     # [(name, size)]
    outputs: list                    # [(name, size)], names without the _out suffix


def signatures(out_dir: Path) -> dict:
    """Function signatures from the generated folder's manifest.json (the generator's
    machine-readable interface): name -> Signature, ports in call order."""
    import json
    man = json.loads((Path(out_dir) / "manifest.json").read_text())
    return {name: Signature(name, [(p["name"], p["size"]) for p in fn["inputs"]],
                            [(p["name"], p["size"]) for p in fn["outputs"]])
            for name, fn in man["functions"].items()}


def parse_header(text: str, prefix: str) -> dict:
    """Function signatures declared in a generated C header: name -> Signature (only to
    check the header against manifest.json)."""
    sigs = {}
    for m in _SIG_RE.finditer(text):
        cname, params = m.group(1), m.group(2)
        assert cname.startswith(prefix + "_"), cname
        ins, outs = [], []
        for par in params.split(", "):
            pm = _PARAM_RE.match(par.strip())
            assert pm, f"unexpected parameter {par!r} in {cname}"
            const, pname, size = pm.group(1), pm.group(2), int(pm.group(3))
            if const:
                ins.append((pname, size))
            else:
                assert pname.endswith("_out"), pname
                outs.append((pname[:-4], size))
        name = cname[len(prefix) + 1:]
        sigs[name] = Signature(name, ins, outs)
    return sigs


def compile_shared(c_file: Path, out: Path, extra=()) -> subprocess.CompletedProcess:
    """Compile one generated .c (and the headers beside it) into the shared library `out`
    with the strict flags; built once per run for the same bytes (tests/gencache.py)."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:      # gcc is a prerequisite (README): its absence is a failure
        pytest.fail("no C compiler (gcc) on PATH: the generated C cannot be checked")
    c_file = Path(c_file)
    inputs = [c_file, *sorted(c_file.parent.glob("*.h"))]
    return gencache.compile_so([cc, *GEN_CFLAGS, "-shared", "-fPIC", *extra, "-o", str(out),
                                str(c_file), "-lm"], inputs, out)


class CFunction:
    """A generated C function called through ctypes on batches of states."""

    def __init__(self, lib, prefix: str, sig: Signature):
        self.sig = sig
        self.f = getattr(lib, f"{prefix}_{sig.name}")
        self.f.restype = None
        self.f.argtypes = [ctypes.c_void_p] * (len(sig.inputs) + len(sig.outputs))

    def batch(self, inputs: dict) -> list:
        arrs = [np.ascontiguousarray(inputs[n], dtype=np.float64).reshape(-1, size)
                for n, size in self.sig.inputs]
        N = arrs[0].shape[0]
        outs = [np.full((N, size), np.nan) for _, size in self.sig.outputs]
        bufs = arrs + outs
        base = [a.ctypes.data for a in bufs]
        step = [a.shape[1] * 8 for a in bufs]
        f = self.f
        for i in range(N):
            f(*[b + i * s for b, s in zip(base, step)])
        return outs

    def __call__(self, *args):
        """One state: plain sequences in, list (or tuple of lists) out."""
        ins = {n: np.asarray(a, dtype=float)[None, :] for (n, _), a in zip(self.sig.inputs, args)}
        outs = [o[0].tolist() for o in self.batch(ins)]
        return outs[0] if len(outs) == 1 else tuple(outs)


@dataclass
class GenBuild:
    variant: str
    arm_path: Path
    symbolic: bool
    module: str
    out_dir: Path
    result: object                   # derive.generate.Result
    py: object                       # the generated Python module
    lib: object                      # ctypes.CDLL of the compiled C
    sigs: dict                       # name -> Signature
    c: dict = field(default_factory=dict)   # name -> CFunction

    @property
    def file(self):
        return {p.name: p for p in self.out_dir.iterdir()}

    def py_batch(self, name: str, inputs: dict) -> list:
        """Call the generated Python function on a batch (plain lists in, floats out)."""
        sig = self.sigs[name]
        fn = getattr(self.py, name)
        lists = [np.asarray(inputs[n], dtype=float).reshape(-1, size).tolist()
                 for n, size in sig.inputs]
        N = len(lists[0])
        outs = [np.full((N, size), np.nan) for _, size in sig.outputs]
        single = len(sig.outputs) == 1
        for i in range(N):
            r = fn(*[lst[i] for lst in lists])
            if single:
                r = (r,)
            for o, v in zip(outs, r):
                o[i] = v
        return outs

    def c_batch(self, name: str, inputs: dict) -> list:
        return self.c[name].batch(inputs)

    @property
    def default_parameters(self):
        return np.asarray(self.py.DEFAULT_PARAMETERS, dtype=float) if self.symbolic else None


def import_by_path(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class GenBuilds:
    """Lazy, per-session cache of generated + compiled variants."""

    def __init__(self, root: Path):
        self.root = root
        self._cache = {}

    def get(self, variant: str) -> GenBuild:
        if variant not in self._cache:
            self._cache[variant] = self._build(variant)
        return self._cache[variant]

    def _build(self, variant: str) -> GenBuild:
        arm_key, symbolic = GEN_VARIANTS[variant]
        arm_path = GEN_ARMS[arm_key]
        out_root = self.root / "out"
        res = gencache.generate(arm_path, out_root=out_root, symbolic=symbolic, force=True)
        module = res.module
        out_dir = Path(res.out_dir)
        py = import_by_path(f"_gen_{module}", out_dir / f"{module}.py")
        lib_path = self.root / "lib" / f"lib{module}.so"
        lib_path.parent.mkdir(parents=True, exist_ok=True)
        r = compile_shared(out_dir / f"{module}.c", lib_path)
        if r.returncode != 0:
            pytest.fail(f"generated C for {variant} does not compile with {GEN_CFLAGS}:\n"
                        f"{r.stderr}")
        lib = ctypes.CDLL(str(lib_path))
        sigs = signatures(out_dir)
        b = GenBuild(variant, arm_path, symbolic, module, out_dir, res, py, lib, sigs)
        b.c = {name: CFunction(lib, module, sig) for name, sig in sigs.items()}
        return b


#: The test modules that take longest (set-up included), longest first: `make test` runs
#: them first (--dist loadscope --no-loadscope-reorder keeps this order, one module per
#: worker at a time), so that no long module starts last while the other worker idles.
#: (Ranked from the --durations of whole runs; modules not named keep their order.)
LONG_MODULES = ("test_urdf_import", "test_formulations", "test_sim_experiments",
                "test_hostile_inputs", "test_runtime_unified", "test_safety_inputs",
                "test_redundant_arm", "test_identification_robust", "test_bench_smoke",
                "test_doc_snippets", "test_codegen", "test_install", "test_runtime_fuzz",
                "test_identification_campaign", "test_safety_runtime", "test_c_backend",
                "test_claims_map", "test_c_kernels", "test_runtime_cpose", "test_physics",
                "test_runtime_cstep", "test_cli_errors")


def pytest_collection_modifyitems(session, config, items):
    rank = {m: i for i, m in enumerate(LONG_MODULES)}
    key = {id(it): rank.get(Path(str(it.fspath)).stem, len(rank)) for it in items}
    items.sort(key=lambda it: key[id(it)])          # stable: the rest keep their order


@pytest.fixture(scope="session", autouse=True)
def gen_cache(tmp_path_factory) -> Path:
    """The run's generation and build cache (tests/gencache.py), shared by the xdist
    workers: in the run's base temporary folder, beside the workers' own folders."""
    base = tmp_path_factory.getbasetemp()
    root = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "gencache"
    gencache.set_root(root)
    return root


@pytest.fixture(scope="session")
def gen_root(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("gen")


@pytest.fixture(scope="session")
def gen_builds(gen_root) -> GenBuilds:
    return GenBuilds(gen_root)


@pytest.fixture(scope="session")
def gen_reference():
    """reference(arm_key, symbolic=False) -> codegen_reference.Reference, cached."""
    from codegen_reference import reference_for_arm

    def get(arm_key: str, symbolic: bool = False):
        return reference_for_arm(GEN_ARMS[arm_key], symbolic)
    return get


@pytest.fixture(scope="session")
def gen_python() -> str:
    """The interpreter to run CLI subprocesses with (the one running the tests)."""
    return sys.executable


@pytest.fixture(scope="session")
def gen_urdf_robots(tmp_path_factory):
    """get(key) -> derive.generate.Result of the UR5 ("ur5", tip tool0), the Panda
    ("panda", tip panda_hand_tcp) or the Z1 ("z1", tip gripperStator) from tests/data/robots, generated once per session
    (formulation auto), shared by the test modules that need them. An overlay gives every
    joint encoder_counts_per_rev = 131072 (the URDFs have none), so they have a C step."""
    root = tmp_path_factory.mktemp("urdf_robots")
    robots = {"ur5": ("ur5_robot.urdf", "tool0"), "panda": ("panda.urdf", "panda_hand_tcp"),
              "z1": ("z1.urdf", "gripperStator")}
    cache = {}

    def get(key):
        if key not in cache:
            urdf, tip = robots[key]
            overlay = root / f"{key}.toml"
            overlay.write_text(f'[arm]\nurdf = "{ROOT / "tests" / "data" / "robots" / urdf}"\n'
                               f'tip = "{tip}"\nname = "{key}"\n\n[joint_defaults]\n'
                               'encoder_counts_per_rev = 131072\n')
            cache[key] = gencache.generate(overlay, out_root=root / "out", force=True)
        return cache[key]
    return get


@pytest.fixture
def default_sigint():
    """Python's default SIGINT handler (KeyboardInterrupt) for the test, whatever the
    disposition the suite was started with (a background job or `nohup` ignores SIGINT,
    and a child then inherits SIG_IGN); the previous handler is restored afterwards.
    Yields the argv prefix that starts a Python child with the same default handler."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield [sys.executable, "-c", CHILD_DEFAULT_SIGINT]
    finally:
        signal.signal(signal.SIGINT, old)


#: `python -c CHILD_DEFAULT_SIGINT -m module args...`: run `module` as __main__ with the
#: default SIGINT handler installed first (an inherited SIG_IGN would hide Ctrl-C).
CHILD_DEFAULT_SIGINT = (
    "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "assert sys.argv[1] == '-m'; mod = sys.argv[2]; sys.argv = [mod] + sys.argv[3:]; "
    "runpy.run_module(mod, run_name='__main__', alter_sys=True)")
