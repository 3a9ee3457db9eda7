"""The C backend behind the generated module's API (runtime.cmodel, runtime.clib, derive.cbuild).

Each test builds its library in a copy of generated/tachi_dd3 (a copy per library: the
dynamic loader caches a library by path within a process), so nothing depends on whether
`make derive` has built generated/tachi_dd3/.build/ in this checkout.
"""
import json
import math
import random
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from derive import cbuild
from runtime.errors import ModelLoadError
from runtime.model import BackendNotice, backend_of, load_generated
from runtime_test_support import require_gcc

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "generated" / "tachi_dd3"
MAN = json.loads((SRC / "manifest.json").read_text())
PY = load_generated(str(SRC), backend="python")


def copy_arm(tmp_path, tag="a"):
    d = tmp_path / tag / "tachi_dd3"
    shutil.copytree(SRC, d, ignore=shutil.ignore_patterns(".*"))
    return d


@pytest.fixture(scope="module")
def cmod(tmp_path_factory):
    require_gcc()
    d = copy_arm(tmp_path_factory.mktemp("cbackend"))
    cbuild.build(d)
    m = load_generated(str(d), backend="c")
    assert backend_of(m) == "c"
    return m


def random_args(fn, rng):
    args = [[rng.uniform(-2.0, 2.0) for _ in range(i["size"])] for i in fn["inputs"]]
    for k, i in enumerate(fn["inputs"]):
        if i["name"] in ("M", "B", "K"):      # positive diagonal gains
            args[k] = [rng.uniform(0.5, 3.0) if r % 4 == 0 else 0.0 for r in range(9)]
    return args


def as_tuple(r):
    return r if isinstance(r, tuple) else (r,)


@pytest.mark.parametrize("name", sorted(MAN["functions"]))
def test_every_function_matches_the_generated_python(cmod, name):
    fn = MAN["functions"][name]
    rng = random.Random(name)
    for _ in range(40):
        args = random_args(fn, rng)
        try:
            want = as_tuple(getattr(PY, name)(*args))
        except ZeroDivisionError:
            continue
        got = as_tuple(getattr(cmod, name)(*args))
        assert len(got) == len(want) == len(fn["outputs"])
        for a, b, o in zip(want, got, fn["outputs"]):
            assert type(b) is list and len(b) == o["size"]
            for x, y in zip(a, b):
                assert math.isclose(x, y, rel_tol=1e-10, abs_tol=1e-10), (name, a, b)
        # out= buffers: filled in place and returned; a longer buffer keeps its tail
        bufs = [[7.0] * (o["size"] + 1) for o in fn["outputs"]]
        kw = {"out": bufs[0]} if len(bufs) == 1 else {f"out_{o['name']}": b for o, b in
                                                        zip(fn["outputs"], bufs)}
        res = as_tuple(getattr(cmod, name)(*args, **kw))
        for r, b, a in zip(res, bufs, got):
            assert r is b and b[:-1] == a and b[-1] == 7.0


def test_constants_and_signatures_are_the_modules(cmod):
    import inspect
    for k, v in vars(PY).items():
        if k.isupper():
            assert getattr(cmod, k) == v, k
    for name in MAN["functions"]:
        assert (str(inspect.signature(getattr(cmod, name)))
                == str(inspect.signature(getattr(PY, name)))), name


def bad_values(size):
    ok = [0.1 * (j + 1) for j in range(size)]
    return [ok[:-1], ok + [0.5], None, 3.0, "abc", [ok[0], "0.2"] + ok[2:],
            [ok[0], None] + ok[2:], (x for x in ok[:-1])]


@pytest.mark.parametrize("name", sorted(MAN["functions"]))
def test_bad_inputs_raise_the_pythons_errors_and_never_reach_c(cmod, name):
    fn = MAN["functions"][name]
    good = random_args(fn, random.Random(1))
    cfn = getattr(cmod, name)
    checked = 0
    for k, port in enumerate(fn["inputs"]):
        for j in range(len(bad_values(port["size"]))):
            args = list(good)
            args[k] = bad_values(port["size"])[j]
            try:
                getattr(PY, name)(*args)
                continue        # an element the Python never reads (the C is stricter)
            except (TypeError, ValueError) as e:
                py_err = (type(e), str(e))
            args[k] = bad_values(port["size"])[j]        # a fresh generator
            y_before = list(cfn.__globals__["_y"])
            with pytest.raises(py_err[0]) as ei:
                cfn(*args)
            assert str(ei.value) == py_err[1]
            assert list(cfn.__globals__["_y"]) == y_before     # no C ran
            checked += 1
    assert checked >= 5 * len(fn["inputs"])


def test_auto_is_c_where_a_library_exists_and_python_with_one_notice_elsewhere(tmp_path, cmod):
    with_lib = Path(cmod.LIBRARY).parent.parent
    assert backend_of(load_generated(str(with_lib))) == "c"
    d = copy_arm(tmp_path, "nolib")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        m1 = load_generated(str(d))
        m2 = load_generated(str(d))
    assert backend_of(m1) == backend_of(m2) == "python"
    notes = [x for x in w if issubclass(x.category, BackendNotice)]
    assert len(notes) == 1 and "\n" not in str(notes[0].message)
    with pytest.raises(ModelLoadError, match="no compiled C library") as ei:
        load_generated(str(d), backend="c")
    assert "\n" not in str(ei.value)
    with pytest.raises(ModelLoadError, match="backend must be one of"):
        load_generated(str(d), backend="fortran")


def copy_built(tmp_path, cmod):
    """A copy of the `cmod` fixture's folder with its current library (no build: the
    refusal tests below that only change the files beside it)."""
    d = tmp_path / "built" / "tachi_dd3"
    shutil.copytree(cmod._gen_dir, d)
    return d


def _refused(d, match):
    with pytest.raises(ModelLoadError, match=match) as ei:
        load_generated(str(d), backend="c")
    msg = str(ei.value)
    assert "\n" not in msg and "refused" in msg and "rebuild" in msg
    with warnings.catch_warnings(record=True) as w:      # auto: Python, with the reason
        warnings.simplefilter("always")
        assert backend_of(load_generated(str(d))) == "python"
    assert any(match.split()[0] in str(x.message) for x in w)


def test_a_library_of_a_stale_manifest_is_refused(tmp_path, cmod):
    d = copy_built(tmp_path, cmod)
    man = d / "manifest.json"
    man.write_text(man.read_text() + "\n")
    _refused(d, "stale: manifest.json changed")


def test_a_library_of_edited_sources_is_refused(tmp_path, cmod):
    d = copy_built(tmp_path, cmod)
    src = d / "tachi_dd3.c"
    src.write_text(src.read_text() + "/* edited */\n")
    _refused(d, "stale: the C sources changed")
    with pytest.raises(cbuild.BuildError, match="differs from manifest.json"):
        cbuild.build(d)                  # and it is not rebuilt from edited sources


def test_a_library_of_another_generation_is_refused(tmp_path):
    require_gcc()
    d = copy_arm(tmp_path)
    abi = [ln for ln in (d / "tachi_dd3.h").read_text().splitlines()
           if ln.startswith("#define TACHI_DD3_ABI ")][0].split()[-1]
    # another generation: every file carries the ABI value (the .c files check it against
    # the headers at compile time), so all of them change, and then come back
    names = ("tachi_dd3.h", "tachi_dd3.c", "tachi_dd3_step.h", "tachi_dd3_step.c")
    for fn in names:
        p = d / fn
        p.write_text(p.read_text().replace(abi, "0x12345678UL"))
    cbuild.build(d, check_sources=False)
    for fn in names:
        shutil.copyfile(SRC / fn, d / fn)
    _refused(d, "another generation")


def test_a_library_of_another_scalar_type_is_refused(tmp_path, cmod):
    d = copy_built(tmp_path, cmod)       # a double library ...
    man = d / "manifest.json"            # ... beside sources that say float
    man.write_text(man.read_text().replace('"c_scalar": "double"', '"c_scalar": "float"'))
    _refused(d, "another scalar type")


def test_a_library_of_another_arm_is_refused(tmp_path):
    require_gcc()
    d = copy_arm(tmp_path)
    cbuild.build(d, arm_override="ur5")
    _refused(d, "another arm")


def test_the_build_is_invisible_to_check_generated_and_up_to_date_builds_are_skipped(tmp_path):
    require_gcc()
    d = copy_arm(tmp_path)
    lib = cbuild.build(d)
    mtime = lib.stat().st_mtime_ns
    assert cbuild.build(d) == lib and lib.stat().st_mtime_ns == mtime
    from derive.generate import compare, generate
    assert compare(generate(ROOT / "arms" / "tachi_dd3.toml", d.parent, write=False)) == []
    ignored = subprocess.run(["git", "check-ignore", "-q", "generated/tachi_dd3/.build/libx.so"],
                             cwd=ROOT)
    assert ignored.returncode == 0


def test_without_a_compiler_derive_notes_it_and_cbuild_fails_with_one_line(tmp_path, capsys,
                                                                           monkeypatch):
    d = copy_arm(tmp_path)
    monkeypatch.setattr(cbuild, "find_compiler", lambda: None)
    from derive.__main__ import _build_library
    assert _build_library(d, quiet=False) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no C compiler found" in err
    r = subprocess.run([sys.executable, "-m", "derive.cbuild", str(d)], cwd=ROOT,
                       env={"PATH": str(tmp_path / "nothing"), "CC": "no-such-cc"},
                       capture_output=True, text=True)
    assert r.returncode == 4 and r.stderr.count("\n") == 1 and "no C compiler" in r.stderr
    assert not (d / ".build").exists()


def test_lengths_are_checked_per_input_not_in_total(cmod):
    """q one short and qd one long give the right total: refused all the same."""
    for m in (PY, cmod):
        with pytest.raises(ValueError, match="not enough values to unpack"):
            m.coriolis([0.1, 0.2], [0.1, 0.2, 0.3, 0.4])


def test_a_copy_has_its_own_buffers_and_the_same_results(cmod):
    """The first object calls the library's own buffers without arguments; a copy passes
    its own buffer: both agree with the Python and do not disturb each other."""
    other = cmod.copy()
    assert cmod.SHARES_LIBRARY_BUFFERS and not other.SHARES_LIBRARY_BUFFERS
    rng = random.Random(5)
    for name in ("impedance_torque_cartesian", "force_estimate_cartesian", "inertia"):
        fn = MAN["functions"][name]
        a, b = random_args(fn, rng), random_args(fn, rng)
        ra = as_tuple(getattr(cmod, name)(*a))
        rb = as_tuple(getattr(other, name)(*b))
        assert getattr(cmod, name).__globals__["_b"] is not getattr(other, name).__globals__["_b"]
        for got, want in ((ra, as_tuple(getattr(PY, name)(*a))),
                          (rb, as_tuple(getattr(PY, name)(*b)))):
            for x, y in zip(got, want):
                assert all(math.isclose(u, v, rel_tol=1e-10, abs_tol=1e-10)
                           for u, v in zip(x, y)), name


def test_a_library_of_another_shim_version_is_refused(cmod, monkeypatch):
    from runtime import clib
    monkeypatch.setattr(clib, "SHIM_VERSION", clib.SHIM_VERSION + 1)
    monkeypatch.setattr(clib, "_VERIFIED", {})           # not the checked-before shortcut
    with pytest.raises(ModelLoadError, match="another runtime version") as ei:
        clib.open_library(cmod._gen_dir, cmod._module_name, cmod.LIBRARY)
    assert "\n" not in str(ei.value)


def test_the_shims_input_limit_is_the_runtimes():
    from runtime import clib, faults
    assert clib.INPUT_LIMIT == faults.INPUT_LIMIT
    src = clib.shim_source("m", "m", "0", "0", True, {})
    assert f"{faults.INPUT_LIMIT}LL" in src and f"return {clib.STEP_FAST_PATH_REFUSED};" in src


def test_a_library_checked_before_is_checked_again_when_a_file_changes(cmod, tmp_path):
    """open_library's shortcut (the files unchanged since the last check) never hides a
    change: the manifest edited after a successful open is refused at the next."""
    from runtime import clib
    d = tmp_path / "tachi_dd3"
    shutil.copytree(cmod._gen_dir, d)                 # with its .build: a new library path
    lib = clib.open_library(str(d), "tachi_dd3")
    assert clib.open_library(str(d), "tachi_dd3") is lib          # the shortcut
    man = d / "manifest.json"
    man.write_text(man.read_text() + " ")
    with pytest.raises(ModelLoadError, match="stale: manifest.json changed"):
        clib.open_library(str(d), "tachi_dd3")
