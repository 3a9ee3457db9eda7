"""Code generation: determinism, headers, strict C, reentrancy, skip-when-unchanged, --check."""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

import gencache
from derive import GENERATOR_VERSION
from derive.generate import generate
from derive.backends.cflags import C_FLAGS  # the one definition of the warning flags

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_ARM = ROOT / "arms" / "tachi_dd3.toml"
VARIANTS = ["tachi_dd3", "offset_dd3", "tachi_dd3_sym"]


def tree_bytes(d: Path) -> dict:
    """The artefacts of a generated folder (the .fingerprint stamp is not one)."""
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())
            if p.is_file() and not p.name.startswith(".")}


# ------------------------------------------------------------------ determinism

def test_generate_twice_in_process_is_identical(gen_builds):
    b = gen_builds.get("offset_dd3")
    # the fixture's generation may have run in the other xdist worker (tests/gencache.py)
    first = b.result if gencache.derived_here(b.result) else \
        generate(b.arm_path, out_root=b.out_dir.parent, force=True, write=False)
    again = generate(b.arm_path, out_root=b.out_dir.parent, symbolic=False, force=True,
                     write=False)
    assert again.files == first.files == b.result.files
    assert {k: v.encode() for k, v in again.files.items()} == tree_bytes(b.out_dir)


def test_generate_is_deterministic_across_hash_seeds(tmp_path, gen_python):
    """Two fresh interpreters with different PYTHONHASHSEED: identical bytes."""
    procs = {}
    for seed in ("0", "12345"):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        procs[seed] = subprocess.Popen(
            [gen_python, "-m", "derive", "arms/tachi_dd3.toml", "--force", "--quiet",
             "--out", str(tmp_path / seed)], cwd=ROOT, env=env,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for seed, p in procs.items():
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    a, b = (tree_bytes(tmp_path / s / "tachi_dd3") for s in procs)
    assert a == b
    assert set(a) == {"tachi_dd3.py", "tachi_dd3.h", "tachi_dd3.c", "tachi_dd3.urdf",
                      "tachi_dd3_step.h", "tachi_dd3_step.c", "manifest.json"}


# ------------------------------------------------------------------ headers

@pytest.mark.parametrize("variant", VARIANTS)
def test_headers(gen_builds, variant):
    b = gen_builds.get(variant)
    manifest = json.loads((b.out_dir / "manifest.json").read_text())
    sha = hashlib.sha256(b.arm_path.read_bytes()).hexdigest()
    assert manifest["arm_sha256"] == sha and manifest["version"] == GENERATOR_VERSION
    ops = manifest["ops"]
    total = sum(ops.values())
    expected = {f"{b.module}{ext}" for ext in (".py", ".h", ".c", ".urdf")}
    if not manifest["options"]["symbolic"]:      # the C control step comes with baked arms
        expected |= {f"{b.module}_step.h", f"{b.module}_step.c"}
    assert set(manifest["files"]) == expected
    for name, digest in manifest["files"].items():
        assert hashlib.sha256((b.out_dir / name).read_bytes()).hexdigest() == digest, name
    for name in sorted(expected - {f"{b.module}{ext}" for ext in (".py", ".h", ".c", ".urdf")}):
        head = "\n".join((b.out_dir / name).read_text().splitlines()[:6])
        assert "DO NOT EDIT" in head and GENERATOR_VERSION in head and sha in head, name
        assert f"impedance_torque_cartesian {ops['impedance_torque_cartesian']}" in head, name
    for ext in (".py", ".h", ".c", ".urdf"):
        text = (b.out_dir / f"{b.module}{ext}").read_text()
        head = "\n".join(text.splitlines()[:8])
        assert "DO NOT EDIT" in head, ext
        assert GENERATOR_VERSION in head, ext
        assert sha in head, ext
        assert "Operation count" in head, ext
        if ext != ".urdf":
            assert f"Operation count: {total} ops in {len(ops)} functions" in head, ext
    # per-function op counts, in the Python and C headers
    for ext, prefix in ((".py", ""), (".h", f"{b.module}_")):
        text = (b.out_dir / f"{b.module}{ext}").read_text()
        for fn, n in ops.items():
            assert re.search(rf"^\W+{prefix}{fn}\s+{n} ops \(", text, re.M), (ext, fn, n)
    # every function documents its own count
    py = (b.out_dir / f"{b.module}.py").read_text()
    for fn, n in ops.items():
        body = py.split(f"\ndef {fn}(", 1)[1].split("\ndef ", 1)[0]
        assert f"{n} operations." in body, fn


# ------------------------------------------------------------------ C

@pytest.mark.parametrize("variant", VARIANTS)
def test_c_compiles_strictly(gen_builds, variant, tmp_path):
    """gcc -std=c99 -Wall -Wextra -pedantic -Werror (the shared library of conftest is
    built with the same flags); also as an object file with -O0 and with -O3."""
    b = gen_builds.get(variant)
    manifest = json.loads((b.out_dir / "manifest.json").read_text())
    missing = [f for f in manifest["functions"] if not hasattr(b.lib, f"{b.module}_{f}")]
    assert not missing, f"the shared library does not export {missing}"
    cc = shutil.which("gcc")
    for opt in ("-O0", "-O3"):
        r = subprocess.run([cc, *C_FLAGS, opt,
                            "-c", str(b.out_dir / f"{b.module}.c"), "-o",
                            str(tmp_path / f"x{opt}.o")], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
    # the header is self-contained and C++-clean enough to include from a C file alone
    (tmp_path / "use.c").write_text(f'#include "{b.module}.h"\nint main(void) {{ return 0; }}\n')
    r = subprocess.run([cc, *C_FLAGS,
                        "-I", str(b.out_dir), "-c", str(tmp_path / "use.c"), "-o",
                        str(tmp_path / "use.o")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def c_code(text: str) -> str:
    """C text without comments and string literals."""
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r"//[^\n]*", " ", text)
    return re.sub(r'"(\\.|[^"\\])*"', '""', text)


def allocations(code: str) -> list:
    return [w for w in ("malloc", "calloc", "realloc", "free", "alloca")
            if re.search(rf"\b{w}\s*\(", code)]


def mutable_state(code: str) -> list:
    """Declarations of static or file-scope objects that are not const."""
    bad = []
    for m in re.finditer(r"\bstatic\b([^;={]*)", code):      # static: functions or const only
        decl = m.group(1)
        if "(" not in decl and "const" not in decl.split():
            bad.append("static" + decl)
    depth = 0
    for line in code.splitlines():                          # file-scope object definitions
        if depth == 0 and re.match(r"\s*(extern\s+)?(static\s+)?(unsigned\s+)?"
                                   r"(double|float|int|long|char|size_t)\b", line) \
                and "(" not in line.split("=")[0] and "const" not in line.split("=")[0]:
            bad.append(line.strip())
        depth += line.count("{") - line.count("}")
    return bad


@pytest.mark.parametrize("variant", VARIANTS)
def test_c_has_no_allocation_or_mutable_static_state(gen_builds, variant):
    b = gen_builds.get(variant)
    for ext in (".c", ".h"):
        code = c_code((b.out_dir / f"{b.module}{ext}").read_text())
        assert allocations(code) == [], ext
        assert mutable_state(code) == [], ext


def test_c_reentrancy_checks_can_fail():
    bad = c_code("/* malloc( in a comment is fine */\nstatic double counter = 0;\n"
                 "double last_q[3];\nconst double ok[2] = {1.0, 2.0};\n"
                 "static inline double f(double x) { static int calls; return x; }\n"
                 "void g(void) { double *p = malloc(8); free(p); }\n")
    assert allocations(bad) == ["malloc", "free"]
    found = mutable_state(bad)
    for decl in ("static double counter ", "static int calls", "double last_q[3];"):
        assert decl in found
    assert not any("ok[2]" in d or "f(double" in d for d in found)
    assert allocations(c_code("/* malloc(3) */ int x(void);")) == []


# ------------------------------------------------------------------ skip when unchanged

def test_skip_when_unchanged(tmp_path):
    arm = tmp_path / "arm.toml"
    shutil.copy(DEFAULT_ARM, arm)
    out = tmp_path / "out"
    first = generate(arm, out_root=out)
    assert not first.skipped and first.files
    before = tree_bytes(first.out_dir)
    second = generate(arm, out_root=out)
    assert second.skipped and not second.files
    assert tree_bytes(first.out_dir) == before
    # a touch without a content change keeps it up to date (keyed on the hash)
    os.utime(arm, (1e9, 1e9))
    assert generate(arm, out_root=out).skipped
    # a content change (even a comment) regenerates, with the new hash in the headers
    arm.write_text(arm.read_text() + "\n# edited\n")
    third = generate(arm, out_root=out)
    assert not third.skipped
    sha = hashlib.sha256(arm.read_bytes()).hexdigest()
    assert sha in (third.out_dir / "tachi_dd3.py").read_text()
    assert generate(arm, out_root=out).skipped
    # a hand-edited output file is not "up to date" either
    py = third.out_dir / "tachi_dd3.py"
    py.write_text(py.read_text() + "# hand edit\n")
    fourth = generate(arm, out_root=out)
    assert not fourth.skipped
    assert "# hand edit" not in py.read_text()
    # the symbolic variant has its own fingerprint and directory
    sym = generate(arm, out_root=out, symbolic=True)
    assert not sym.skipped and sym.out_dir != third.out_dir
    assert generate(arm, out_root=out).skipped


# ------------------------------------------------------------------ --check

def run_check(gen_python, *args, cwd=ROOT):
    return subprocess.run([gen_python, "-m", "derive", "--check", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_check_passes_on_committed_default_arm(gen_python):
    before = tree_bytes(ROOT / "generated" / "tachi_dd3")
    r = run_check(gen_python, "arms/tachi_dd3.toml")
    assert r.returncode == 0, r.stderr
    assert tree_bytes(ROOT / "generated" / "tachi_dd3") == before


@pytest.mark.parametrize("edit", ["modify", "delete", "extra"])
def test_check_fails_after_editing_a_copy(gen_python, tmp_path, edit):
    out = tmp_path / "gen"
    shutil.copytree(ROOT / "generated" / "tachi_dd3", out / "tachi_dd3")
    target = out / "tachi_dd3" / "tachi_dd3.c"
    if edit == "modify":
        target.write_text(target.read_text().replace("0.4", "0.41", 1))
    elif edit == "delete":
        target.unlink()
    else:
        (out / "tachi_dd3" / "notes.txt").write_text("x\n")
    before = tree_bytes(out / "tachi_dd3")
    r = run_check(gen_python, "arms/tachi_dd3.toml", "--out", str(out))
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert "check-generated:" in r.stderr and "Traceback" not in r.stderr
    assert tree_bytes(out / "tachi_dd3") == before, "--check must not write"


def test_check_compares_artefacts_not_the_source_fingerprint(monkeypatch):
    """A docstring edit in a generator source changes the fingerprint (so `derive` does
    not skip) but no artefact: `--check` must still pass, and the manifest must not
    carry the fingerprint."""
    from derive import generate as gen
    committed = ROOT / "generated" / "tachi_dd3"
    assert "fingerprint" not in json.loads((committed / "manifest.json").read_text())
    fresh = gen.generate(DEFAULT_ARM, ROOT / "generated", write=False)
    assert gen.compare(fresh) == []
    monkeypatch.setattr(gen, "generator_fingerprint", lambda: "a docstring was edited")
    edited = gen.generate(DEFAULT_ARM, ROOT / "generated", write=False)
    assert gen.compare(edited) == [], "a source-only change must not fail --check"
    fp = gen.input_fingerprint(gen.load_arm(DEFAULT_ARM), gen.options(False))
    assert not gen.up_to_date(committed, fp), "but it must not skip a regeneration"


def test_manifest_is_the_machine_readable_interface(gen_builds):
    """manifest.json lists every generated function with its ports in call order, their
    sizes and units, and its op count; the generated Python's signatures agree."""
    import ast
    b = gen_builds.get("tachi_dd3")
    man = json.loads((b.out_dir / "manifest.json").read_text())
    tree = ast.parse((b.out_dir / f"{b.module}.py").read_text())
    sigs = {f.name: [a.arg for a in f.args.args] for f in tree.body
            if isinstance(f, ast.FunctionDef) and not f.name.startswith("_")}
    assert set(man["functions"]) == set(sigs) == set(man["ops"])
    for name, fn in man["functions"].items():
        assert [p["name"] for p in fn["inputs"]] == sigs[name][:len(fn["inputs"])], name
        assert fn["ops"] == man["ops"][name] and fn["formulation"] in ("closed", "recursive")
        for p in fn["inputs"] + fn["outputs"]:
            assert p["size"] >= 1 and p["unit"], (name, p)
    eq8 = man["functions"]["impedance_torque_cylindrical"]
    assert [p["unit"] for p in eq8["inputs"]][:4] == ["rad", "rad/s", "rad/s^2", "m, rad, m"]
    assert eq8["outputs"] == [{"name": "tau", "size": 3, "unit": "N*m",
                               "doc": eq8["outputs"][0]["doc"]}]
    from derive.armload import load_arm
    assert man["n_joints"] == 3 and [j["torque_limit"] for j in man["joints"]] == \
        [j.torque_limit for j in load_arm(b.arm_path).joints]


def test_check_does_not_depend_on_the_cwd(gen_python, tmp_path):
    r = run_check(gen_python, str(DEFAULT_ARM), "--out", str(ROOT / "generated"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr


def test_fingerprint_covers_every_module_generation_uses(gen_python, tmp_path):
    """A module that shapes the generated files but is left out of FINGERPRINT_SOURCES
    would let `make derive` skip a needed regeneration: generate in a fresh process and
    check every derive/runtime module it loaded is fingerprinted."""
    code = ("import sys, json; from derive.generate import generate; "
            f"generate({str(DEFAULT_ARM)!r}, out_root={str(tmp_path)!r}, force=True); "
            "print(json.dumps(sorted(m.__file__ for m in list(sys.modules.values()) "
            "if getattr(m, '__file__', None))))")
    r = subprocess.run([gen_python, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    from derive.generate import FINGERPRINT_SOURCES
    covered = {p.resolve() for pat in FINGERPRINT_SOURCES for p in ROOT.glob(pat)}
    used = {Path(f).resolve() for f in json.loads(r.stdout.splitlines()[-1])}
    ours = {f for f in used if f.is_relative_to(ROOT / "derive") or
            f.is_relative_to(ROOT / "runtime")}
    missing = sorted(str(f.relative_to(ROOT)) for f in ours - covered)
    assert not missing, f"modules used by generation but not fingerprinted: {missing}"


def test_missing_c_compiler_is_a_warning_not_silence(gen_python, tmp_path):
    """Without a C compiler the code is still written, and derive says the C was not
    compile-checked (stderr), rather than skipping the check silently."""
    env = dict(os.environ, PATH=str(tmp_path / "nothing-here"), CC="no-such-cc")
    r = subprocess.run([gen_python, "-m", "derive", str(DEFAULT_ARM), "--out",
                        str(tmp_path / "out")], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "warning: no C compiler found" in r.stderr and "not compile-checked" in r.stderr
    assert (tmp_path / "out" / "tachi_dd3" / "tachi_dd3.c").is_file()
