"""The C backend's fast path: the generated CPython extension (derive/backends/pyext.py,
derive.cextbuild, runtime.cext) behind the generated module's API.

Parity with the generated Python (every function of the paper's arm and of the UR5 URDF,
random inputs, new lists and out= buffers), the Python's errors word for word before any C
runs, the refusals (stale, another arm, scalar type, sources, wrapper version), the
fallback to the ctypes path without Python's headers, the determinism of the rendered
wrapper. Each extension is built at -O0 (conftest: TACHI_CBUILD_OPT) in a copy of a generated
folder: the dynamic loader caches a shared object by path within a process.
"""
import array
import inspect
import json
import math
import random
import shutil
import threading
import warnings
from pathlib import Path

import pytest

from derive import cbuild, cextbuild
from runtime import cext
from runtime.errors import ModelLoadError
from runtime.model import BackendNotice, backend_of, c_path_of, load_generated
from runtime_test_support import require_gcc

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "generated" / "tachi_dd3"
PY = load_generated(str(SRC), backend="python")


def copy_arm(tmp_path, src=SRC, tag="a", build=False):
    d = tmp_path / tag / Path(src).name
    shutil.copytree(src, d, ignore=None if build else shutil.ignore_patterns(".*"))
    return d


def built(d):
    require_gcc()
    if cextbuild.python_include() is None:
        pytest.fail("no Python.h for this interpreter: the extension cannot be tested")
    return cextbuild.build_extension(d)


@pytest.fixture(scope="module")
def ext_dir(tmp_path_factory):
    """A copy of generated/tachi_dd3 with its ctypes library and its extension (the tests
    below copy it with its .build folder instead of building again)."""
    d = copy_arm(tmp_path_factory.mktemp("cext"))
    cbuild.build(d)
    built(d)
    return d


@pytest.fixture(scope="module")
def ext(ext_dir):
    m = load_generated(str(ext_dir), backend="c")
    assert backend_of(m) == "c" and c_path_of(m) == "extension", m
    return m


@pytest.fixture(scope="module")
def ur5(tmp_path_factory, gen_urdf_robots):
    d = copy_arm(tmp_path_factory.mktemp("cext_ur5"), gen_urdf_robots("ur5").out_dir)
    built(d)
    return load_generated(str(d), backend="python"), load_generated(str(d), backend="c"), \
        json.loads((d / "manifest.json").read_text())


def random_args(fn, rng):
    args = [[rng.uniform(-2.0, 2.0) for _ in range(i["size"])] for i in fn["inputs"]]
    for k, i in enumerate(fn["inputs"]):
        if i["name"] in ("M", "B", "K"):          # positive diagonal gains
            n = math.isqrt(i["size"])
            args[k] = [rng.uniform(0.5, 3.0) if r % (n + 1) == 0 else 0.0 for r in range(i["size"])]
    return args


def as_tuple(r):
    return r if isinstance(r, tuple) else (r,)


def close(a, b):
    return all(math.isclose(x, y, rel_tol=1e-10, abs_tol=1e-10) for x, y in zip(a, b))


def check_parity(py, c, man, rounds):
    checked = 0
    for name, fn in sorted(man["functions"].items()):
        rng = random.Random(name)
        cfn = getattr(c, name)
        for r in range(rounds):
            args = random_args(fn, rng)
            try:
                want = as_tuple(getattr(py, name)(*args))
            except ZeroDivisionError:
                continue
            got = as_tuple(cfn(*args))
            assert len(got) == len(want) == len(fn["outputs"]), name
            for a, b, o in zip(want, got, fn["outputs"]):
                assert type(b) is list and len(b) == o["size"] and close(a, b), (name, o["name"])
            # out= buffers, by keyword and positionally: a longer list keeps its tail, any
            # other buffer (array.array) gets per-index stores; the buffers are returned
            bufs = [[7.0] * (o["size"] + 1) if r % 2 else array.array("d", [7.0] * o["size"])
                    for o in fn["outputs"]]
            kw = {"out": bufs[0]} if len(bufs) == 1 else {
                f"out_{o['name']}": b for o, b in zip(fn["outputs"], bufs)}
            res = as_tuple(cfn(*args, **kw) if r % 3 else cfn(*args, *bufs))
            for x, b, a in zip(res, bufs, want):
                assert x is b and close(a, b[:len(a)]), name
                assert len(b) == len(a) or b[-1] == 7.0
            # inputs by keyword and as tuples or generators, as the Python takes them
            names = [i["name"] for i in fn["inputs"]]
            alt = as_tuple(cfn(**dict(zip(names, (tuple(a) for a in args)))))
            gen = as_tuple(cfn(*[(x for x in a) for a in args]))
            assert all(close(a, b) and close(a, g) for a, b, g in zip(want, alt, gen)), name
            checked += 1
    return checked


def test_every_function_of_the_paper_arm_matches_the_generated_python(ext):
    man = json.loads((SRC / "manifest.json").read_text())
    assert check_parity(PY, ext, man, rounds=6) >= 6 * len(man["functions"]) - 6


def test_every_function_of_the_ur5_matches_the_generated_python(ur5):
    py, c, man = ur5
    assert c_path_of(c) == "extension"
    assert check_parity(py, c, man, rounds=3) >= 3 * len(man["functions"]) - 3


def test_constants_signatures_and_copies_are_the_modules(ext):
    for k, v in vars(PY).items():
        if k.isupper():
            assert getattr(ext, k) == v, k
    man = json.loads((SRC / "manifest.json").read_text())
    for name in man["functions"]:
        assert (str(inspect.signature(getattr(ext, name)))
                == str(inspect.signature(getattr(PY, name)))), name
    other = ext.copy()
    assert c_path_of(other) == "extension" and other is not ext and other.EXTENSION == ext.EXTENSION
    q = [0.1, 0.2, 0.3]
    assert other.inertia(q) == ext.inertia(q)
    assert ext.LIBRARY.endswith("libtachi_dd3.so")       # engine="c" finds the ctypes library


def bad_values(size):
    ok = [0.1 * (j + 1) for j in range(size)]
    return [ok[:-1], ok + [0.5], None, 3.0, "abc", [ok[0], "0.2"] + ok[2:],
            [ok[0], None] + ok[2:], (x for x in ok[:-1]), {"a": 1.0}]


def test_bad_inputs_raise_the_pythons_errors_word_for_word_and_never_reach_c(ext):
    man = json.loads((SRC / "manifest.json").read_text())
    checked = 0
    for name, fn in man["functions"].items():
        good = random_args(fn, random.Random(1))
        for k, port in enumerate(fn["inputs"]):
            for j in range(len(bad_values(port["size"]))):
                args = list(good)
                args[k] = bad_values(port["size"])[j]
                try:
                    getattr(PY, name)(*args)
                except (TypeError, ValueError) as e:
                    py_err = (type(e), str(e))
                else:        # an element the Python never reads: the C refuses it all the same
                    py_err = (TypeError, None)
                args[k] = bad_values(port["size"])[j]          # a fresh generator
                bufs = [[7.0] * o["size"] for o in fn["outputs"]]
                with pytest.raises(py_err[0]) as ei:
                    getattr(ext, name)(*args, *bufs)
                assert py_err[1] is None or str(ei.value) == py_err[1], (name, k, j)
                assert all(b == [7.0] * len(b) for b in bufs), name       # no C ran
                checked += 1
    assert checked >= 9 * sum(len(f["inputs"]) for f in man["functions"].values())


def test_calls_that_do_not_bind_raise_the_pythons_type_errors(ext):
    q = [0.1, 0.2, 0.3]
    for call in (lambda m: m.inertia(), lambda m: m.inertia(q, [0.0] * 9, 5),
                 lambda m: m.inertia(q, bogus=1), lambda m: m.inertia(q, q=q),
                 lambda m: m.coriolis(q, out=[0.0] * 3), lambda m: m.force_estimate_cartesian(
                     q, q, q, q, out=[0.0] * 3)):
        with pytest.raises(TypeError) as want:
            call(PY)
        with pytest.raises(TypeError) as got:
            call(ext)
        assert str(got.value) == str(want.value)
    assert close(ext.coriolis(qd=q, q=q, out=None), PY.coriolis(q, q))
    with pytest.raises(ValueError, match="not enough values to unpack"):
        ext.coriolis([0.1, 0.2], [0.1, 0.2, 0.3, 0.4])   # lengths per input, not in total


def test_a_non_positive_pivot_raises_zero_division_before_any_output(ext, ext_dir):
    """A NaN shoulder angle fails the C's pivot checks (the Python returns NaNs there): the ctypes
    path and the extension raise the same ZeroDivisionError, the buffer untouched."""
    from runtime.cmodel import CModule
    ct = CModule(PY, str(ext_dir), "tachi_dd3", str(cbuild.build(ext_dir)))   # up to date
    nan = float("nan")
    for name, extra in (("forward_dynamics", ()), ("forward_dynamics_cartesian", ([0.0] * 3,)),
                        ("forward_dynamics_cylindrical", ([0.0] * 3,))):
        args = ([0.1, nan, 0.3], [0.0] * 3, [0.0] * 3, *extra)
        msgs = []
        for m in (ext, ct):
            out = [7.0] * 3
            with pytest.raises(ZeroDivisionError) as ei:
                getattr(m, name)(*args, out=out)
            assert out == [7.0] * 3
            msgs.append(str(ei.value))
        assert msgs[0] == msgs[1] and msgs[0].startswith(name + ": a pivot")


def test_one_object_serves_every_thread(ext):
    man = json.loads((SRC / "manifest.json").read_text())
    fn = man["functions"]["impedance_torque_cartesian"]
    errors = []

    def work(seed):
        rng = random.Random(seed)
        for _ in range(200):
            args = random_args(fn, rng)
            if not close(ext.impedance_torque_cartesian(*args), PY.impedance_torque_cartesian(*args)):
                errors.append(seed)
    threads = [threading.Thread(target=work, args=(s,)) for s in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []


def _one_line_refusal(fn, match):
    with pytest.raises(ModelLoadError, match=match) as ei:
        fn()
    msg = str(ei.value)
    assert "\n" not in msg and "refused" in msg and "rebuild" in msg, msg
    return msg


def test_a_stale_extension_is_refused_by_its_name_never_loaded_and_replaced_by_a_rebuild(
        tmp_path, ext_dir, monkeypatch):
    d = copy_arm(tmp_path, ext_dir, build=True)
    old = cext.find_extension(str(d), "tachi_dd3")
    man = d / "manifest.json"
    man.write_text(man.read_text() + "\n")
    loaded = []
    monkeypatch.setattr(cext, "import_extension", lambda *a: loaded.append(a))
    _one_line_refusal(lambda: cext.load_extension(PY, str(d), "tachi_dd3"),
                      "stale: built from another manifest.json")
    assert loaded == []
    monkeypatch.undo()
    # a rebuild (here one that claims another arm) takes the new manifest's name, the old
    # one goes; the claim is refused after the import, before any function runs
    new = cextbuild.build_extension(d, arm_override="ur5")
    assert new.is_file() and not Path(old).exists()
    _one_line_refusal(lambda: cext.load_extension(PY, str(d), "tachi_dd3"), "built for another arm")


def test_an_extension_of_other_sources_or_scalar_type_or_version_is_refused(tmp_path, ext_dir,
                                                                             monkeypatch):
    d = copy_arm(tmp_path, ext_dir, build=True)
    path = cext.find_extension(str(d), "tachi_dd3")
    src = d / "tachi_dd3.c"
    text = src.read_text()
    src.write_text(text + "/* edited */\n")
    _one_line_refusal(lambda: cext.import_extension(str(d), "tachi_dd3", path),
                      "stale: the C sources changed")
    src.write_text(text)
    monkeypatch.setattr(cext, "EXT_VERSION", cext.EXT_VERSION + 1)
    _one_line_refusal(lambda: cext.import_extension(str(d), "tachi_dd3", path),
                      "another runtime version")
    monkeypatch.undo()
    # sources that say float beside a double extension (renamed to the new manifest's name)
    man = d / "manifest.json"
    man.write_text(man.read_text().replace('"c_scalar": "double"', '"c_scalar": "float"'))
    _, sha = cext._manifest(str(d))
    shutil.copyfile(path, cext.extension_path(str(d), "tachi_dd3", sha))
    _one_line_refusal(lambda: cext.load_extension(PY, str(d), "tachi_dd3"),
                      "another scalar type")


def test_a_refused_extension_gives_one_notice_and_the_ctypes_path(tmp_path, ext_dir, monkeypatch):
    d = copy_arm(tmp_path, ext_dir, build=True)          # with the library, which is current
    why = f"{d}/.build/x.so: refused, built for another arm (arm ur5 in the extension, ...)"

    def refuse(*a):
        raise ModelLoadError(why)
    monkeypatch.setattr(cext, "import_extension", refuse)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        m = load_generated(str(d), backend="c")
    assert c_path_of(m) == "ctypes" and m.C_PATH == "ctypes"
    notes = [str(x.message) for x in w if issubclass(x.category, BackendNotice)]
    assert len(notes) == 1 and notes[0].startswith(why) and "ctypes" in notes[0]
    assert close(m.inertia([0.1, 0.2, 0.3]), PY.inertia([0.1, 0.2, 0.3]))


def test_without_python_headers_derive_notes_it_and_the_c_comes_through_ctypes(tmp_path, capsys,
                                                                               monkeypatch, ext_dir):
    d = copy_arm(tmp_path, ext_dir, build=True)          # the library's stamp: not rebuilt
    for p in (d / ".build").glob("*_pyext*"):
        p.unlink()
    monkeypatch.setattr(cextbuild, "python_include", lambda: None)
    monkeypatch.setenv(cextbuild.EXT_ENV, "1")            # what `make derive` does
    from derive.__main__ import _build_library
    assert _build_library(d, quiet=True) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no Python headers" in err and "ctypes" in err
    assert cextbuild.build_extension(d) is None
    assert not list((d / ".build").glob("*_pyext_*"))
    m = load_generated(str(d), backend="c")
    assert backend_of(m) == "c" and c_path_of(m) == "ctypes"
    assert c_path_of(PY) is None
    q = [0.3, -0.2, 0.5]
    assert close(m.fk_cartesian(q), PY.fk_cartesian(q))


def test_the_rendered_wrapper_is_deterministic_and_says_where_it_comes_from(tmp_path, ext_dir):
    name, text = cextbuild.wrapper_text(SRC)
    assert name == "tachi_dd3_pyext.c"
    assert cextbuild.wrapper_text(SRC) == (name, text)
    assert cextbuild.wrapper_text(copy_arm(tmp_path)) == (name, text)     # nothing of the folder
    assert (ext_dir / ".build" / name).read_text() == text                # what was compiled
    man = json.loads((SRC / "manifest.json").read_text())
    head = text.split("*/", 1)[0]
    assert "Generated by tachi-impedance derive" in head and man["arm_sha256"] in head
    assert f"{sum(f['ops'] for f in man['functions'].values())} ops in {len(man['functions'])}" in head
    for fn_name in man["functions"]:
        assert f"static PyObject *w_{fn_name}(" in text
    other = cextbuild.wrapper_text(SRC, arm_override="ur5")[1]
    diff = [(a, b) for a, b in zip(text.splitlines(), other.splitlines()) if a != b]
    assert len(diff) == 2 and '{"ARM", "tachi_dd3"}' in diff[0][0]      # the identity, the doc
    assert all(a.replace("tachi_dd3", "ur5", 1) == b for a, b in diff)
