"""Hostile and extreme inputs to `python -m derive` (items 5, 7, 8, 9, 12 of the safety review and the
CLI's Ctrl-C and Makefile quoting).

* free text (the description, the arm file's path, URDF robot and link names) reaches
  every generated file escaped for its language: the Python imports with the exact
  docstring and runs nothing, the C compiles strictly and defines only the arm's
  symbols, the URDF and the manifest parse;
* every C file generated for random general arms (n = 1..4, both task spaces)
  compiles with -Wall -Wextra -pedantic -Werror;
* numbers too large for double precision are one error line and exit code 2;
* generated/<arm>/ never disappears while it is replaced;
* a UTF-8 byte-order mark is accepted in arm files and URDFs;
* Ctrl-C exits with 130 and one line; `make derive ARM="a b.toml"` works.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from derive.armfile import ArmFileError
from derive.armload import load_arm
from derive.generate import ROOT, display_path, generate
from derive.outdir import write_atomically
from derive.backends.cflags import C_FLAGS  # the one definition of the warning flags

GOOD = (ROOT / "arms" / "tachi_dd3.toml").read_text()
DESCRIPTION_LINE = ('description = "Tachi-Sakaki-Arai 3-DOF vertically articulated direct-drive '
                    'arm (representative parameters)"')

HOSTILE = [
    '"""; import os; open("PWNED", "w").close(); """',
    "*/ int injected_symbol = 1; /*",
    r"C:\Users\lab\arm.step",
    r"\N{BULLET} \x41 \u0041 \0",
    "'''single''' \"double\" \"\"",
    "??/ trigraphs ??= ??' ??(",
    "-- --> <!-- xml --> ]]> &amp; <robot>",
    "line one\nline two\r\nline three\rend",
    "controls \x00\x01\x07\x08\x0b\x0c\x1b\x7f\t",
    "unicode \u2028 \u2029 \u202e bidi \u2066 \x85 \ufeff \u00e9 \u6f22 \U0001f600",
    "#include <stdio.h>\n#define tachi_dd3_inertia 0\n# newline comment",
    "{{ jinja }} {% raw %} %s %n $(touch PWNED) `touch PWNED`",
]
# folder names with the same kind of trouble (a '/' cannot be in a name)
HOSTILE_DIRS = ['x*', '"""q\\ --> ??/ $(touch PWNED)', "a b 'c'\nnl\r*"]


def toml_str(s: str) -> str:
    from derive.armwrite import _val
    return _val(s)


def run_main(*args):
    """`python -m derive` in process: (exit code, stdout, stderr); an escaping exception
    fails the test."""
    from derive.__main__ import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


def hostile_dir(tmp_path: Path) -> Path:
    d = tmp_path
    for name in HOSTILE_DIRS:
        d = d / name
    d.mkdir(parents=True)
    return d


def nm_defined(obj: Path) -> list:
    r = subprocess.run(["nm", "-g", "--defined-only", str(obj)], capture_output=True,
                       text=True, check=True)
    return [ln.split()[-1] for ln in r.stdout.splitlines() if ln.strip()]


def check_generated_tree(out: Path, module: str, description: str, arm_path: Path,
                         tmp_path: Path):
    files = {p.name for p in out.iterdir()}
    assert {f"{module}.py", f"{module}.h", f"{module}.c", f"{module}.urdf",
            "manifest.json"} <= files
    # Python: imports (in a fresh interpreter, cwd = a scratch dir) with the exact
    # docstring and nothing else defined or run
    scratch = tmp_path / "scratch"
    scratch.mkdir(exist_ok=True)
    code = ("import importlib.util, json, sys\n"
            f"spec = importlib.util.spec_from_file_location('m', {str(out / (module + '.py'))!r})\n"
            "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)\n"
            "print(json.dumps({'doc': m.__doc__, 'names': sorted(vars(m))}))\n")
    r = subprocess.run([sys.executable, "-S", "-c", code], cwd=scratch, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert got["doc"].startswith(description + "\n\nGenerated kinematics"), got["doc"][:200]
    assert "injected_symbol" not in got["names"] and "os" not in got["names"]
    assert not list(scratch.iterdir()) and not (ROOT / "PWNED").exists()
    # C: every C file compiles strictly (also with the header alone) and defines only
    # the arm's own symbols
    for src in sorted(out.glob("*.c")):
        obj = tmp_path / (src.stem + ".o")
        r = subprocess.run(["gcc", *C_FLAGS, "-O1",
                            "-c", str(src), "-o", str(obj)], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        syms = nm_defined(obj)
        assert syms and all(s.startswith(module + "_") for s in syms), syms
    use = tmp_path / "use.c"
    use.write_text(f'#include "{module}.h"\nint main(void) {{ return {module.upper()}_N_JOINTS'
                   " > 0 ? 0 : 1; }\n")
    r = subprocess.run(["gcc", *C_FLAGS, "-I",
                        str(out), "-c", str(use), "-o", str(tmp_path / "use.o")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    # URDF: well-formed XML, the robot named after the arm
    root = ET.parse(out / f"{module}.urdf").getroot()
    assert root.tag == "robot" and root.get("name") == module
    # manifest: JSON with the exact path
    man = json.loads((out / "manifest.json").read_text())
    assert man["arm_file"] == display_path(arm_path, out)
    # every generated file is text that a UTF-8 reader takes, with no NUL or CR
    for p in out.iterdir():
        if p.is_dir():           # .build/: the C backend's library (derive.cbuild), not text
            continue
        text = p.read_bytes().decode("utf-8")
        assert "\x00" not in text and "\r" not in text, p.name


@pytest.mark.parametrize("case", ["all", "backslash_end"])
def test_hostile_description_and_path(tmp_path, case):
    """Item 5: every free-text field and the path, escaped in every generated file."""
    desc = "\n".join(HOSTILE) if case == "all" else 'ends with a quote and a backslash "\\'
    d = hostile_dir(tmp_path)
    arm_path = d / "a*m.toml"
    text = GOOD.replace(DESCRIPTION_LINE, f"description = {toml_str(desc)}")
    text += ("\n[provenance]\nnote = " + toml_str(desc) + "\n")
    arm_path.write_text(text)
    assert load_arm(arm_path).description == desc
    res = generate(arm_path, out_root=tmp_path / "gen", force=True)
    check_generated_tree(res.out_dir, "tachi_dd3", desc, arm_path, tmp_path)
    # the C route through CasADi's code generator and the symbolic variant too
    res = generate(arm_path, out_root=tmp_path / "gen_cs", force=True, c_route="casadi",
                   formulation="recursive")
    check_generated_tree(res.out_dir, "tachi_dd3", desc, arm_path, tmp_path)
    # --write-arm keeps the description exactly
    out_toml = tmp_path / "resolved.toml"
    rc, _, err = run_main(arm_path, "--write-arm", out_toml, "--quiet")
    assert rc == 0, err
    assert load_arm(out_toml).description == desc


URDF_HOSTILE = """<?xml version="1.0"?>
<robot name="r&quot;&quot;&quot;*/ evil">
  <link name="base */ /* &quot;&quot;&quot;"/>
  <link name="tip --&gt; ??/ \\N{{BULLET}} C:\\Users"><inertial><mass value="1.0"/>
    <origin xyz="0.2 0 0"/>
    <inertia ixx="0.001" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j &quot;&quot;&quot; */" type="revolute">
    <parent link="base */ /* &quot;&quot;&quot;"/><child link="tip --&gt; ??/ \\N{{BULLET}} C:\\Users"/>
    <axis xyz="0 1 0"/><limit effort="5"/>
  </joint>
</robot>
"""


def test_hostile_urdf_names(tmp_path):
    """Item 5: URDF robot, link and joint names (the imported description, the notes)."""
    d = hostile_dir(tmp_path)
    p = d / "ro*bot.urdf"
    p.write_text(URDF_HOSTILE.format())
    tip = 'tip --> ??/ \\N{BULLET} C:\\Users'
    arm = load_arm(p, tip=tip)
    assert arm.name == "r______evil" and arm.joints[0].name == "j_______"
    assert "*/" in arm.description and '"""' in arm.description
    res = generate(p, out_root=tmp_path / "gen", force=True, tip=tip)
    check_generated_tree(res.out_dir, arm.name, arm.description, p, tmp_path)


# ---------------------------------------------------------------- item 7

from sweeps import TEST_ALL  # noqa: E402

SEEDS_PER_N = 4 if TEST_ALL else 1     # make test: one random arm per n; make test-all: four


def _generate_random(args):
    n, seed, d = args
    from derive.random_arm import random_arm
    from derive.armwrite import resolved_arm_text
    arm = random_arm(np.random.default_rng(seed), n, name=f"rnd{n}_{seed}")
    assert arm.task_spaces == ("cartesian", "cylindrical")
    path = Path(d) / f"rnd{n}_{seed}.toml"
    path.write_text(resolved_arm_text(arm))
    res = generate(path, out_root=Path(d) / "gen", force=True)   # compile-checks every .c
    return sorted(k for k in res.files if k.endswith(".c"))


def test_random_arms_compile_strictly(tmp_path):
    """Item 7: every generated C file of random general arms (n = 1..4, SEEDS_PER_N seeds
    each, both task spaces) compiles with -Wall -Wextra -pedantic -Werror (the generator's
    own check; e.g. `--0.12` from a fused x - c*b with a negative literal c fails it)."""
    jobs = [(n, 1000 + seed, str(tmp_path)) for n in (1, 2, 3, 4) for seed in range(SEEDS_PER_N)]
    import multiprocessing as mp
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as ex:
        results = list(ex.map(_generate_random, jobs))
    for (n, seed, _), cfiles in zip(jobs, results):
        assert cfiles == [f"rnd{n}_{seed}.c", f"rnd{n}_{seed}_step.c"], cfiles


# ---------------------------------------------------------------- item 8

HUGE = {
    "int_400_digits_mass": ("mass = 3.5", "mass = " + "9" * 400, "joint[1].link.mass"),
    "origin_1e160": ("origin_xyz = [0.4, 0.0, 0.0]", "origin_xyz = [1e160, 0.0, 0.0]",
                     "joint[2].origin_xyz[0]"),
    "mass_1.7e308": ("mass = 3.5", "mass = 1.7e308", "joint[1].link.mass"),
    "point_1e308": ("point = [0.35, 0.0, 0.0]", "point = [1e308, 1e308, 0.0]",
                    "end_effector.point[0]"),
    "gravity_neg_int": ("gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, 0.0, -" + "1" * 320 + "]",
                        "arm.gravity[2]"),
    "inertia_1e200": ("ixx = 0.09", "ixx = 1e200", "joint[0].link.inertia.ixx"),
    "counts_400_digits": ("encoder_counts_per_rev = 163840",
                          "encoder_counts_per_rev = " + "7" * 400,
                          "joint[0].encoder_counts_per_rev"),
}


@pytest.mark.parametrize("case", sorted(HUGE))
def test_huge_numbers_in_arm_file(tmp_path, case):
    """Item 8: one line per bad value naming the file and the key, exit code 2, no
    traceback."""
    old, new, key = HUGE[case]
    p = tmp_path / "huge.toml"
    assert old in GOOD
    p.write_text(GOOD.replace(old, new, 1))
    rc, _, err = run_main(p, "--out", tmp_path / "gen")
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert lines[0].startswith(f"error: {p}: {key}: "), err
    assert len(lines) == (2 if case == "point_1e308" else 1), err     # one per bad value
    assert all(ln.startswith(f"error: {p}: ") and len(ln) < 400 for ln in lines), err
    assert not (tmp_path / "gen").exists()


def test_tiny_and_extreme_but_finite_values_never_trace(tmp_path):
    """Values inside the limits that still overflow a derived constant: one error line."""
    p = tmp_path / "tiny.toml"
    p.write_text(GOOD.replace('coulomb_model = "sign"', 'coulomb_model = "tanh"\n'
                              'tanh_velocity = 1e-310'))
    rc, _, err = run_main(p, "--out", tmp_path / "gen")
    assert rc in (0, 2), err
    if rc == 2:
        assert len(err.strip().splitlines()) == 1 and err.startswith(f"error: {p}: "), err


URDF_ONE = """<robot name="one">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="{com}"/><mass value="{mass}"/>
    <inertia ixx="{ixx}" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="{xyz}"/><axis xyz="0 1 0"/><limit effort="5"/></joint>
</robot>
"""


@pytest.mark.parametrize("field,value", [("mass", "1.7e308"), ("mass", "9" * 400),
                                         ("xyz", "1e160 0 0"), ("com", "1e308 1e308 0"),
                                         ("ixx", "1e300")])
def test_huge_numbers_in_urdf(tmp_path, field, value):
    vals = {"com": "0.2 0 0", "mass": "1.0", "ixx": "0.001", "xyz": "0 0 0.1"}
    vals[field] = value
    p = tmp_path / "huge.urdf"
    p.write_text(URDF_ONE.format(**vals))
    rc, _, err = run_main(p, "--tip", "l1", "--out", tmp_path / "gen")
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith(f"error: {p}: "), err
    assert not (tmp_path / "gen").exists()


# ---------------------------------------------------------------- item 9

FILES = {"a.py": "x = 1\n" * 2000, "manifest.json": "{}\n", "b.c": "int b;\n" * 2000}


def test_swap_never_leaves_the_folder_missing(tmp_path, monkeypatch):
    """Item 9: after every filesystem step of a replacement, out/manifest.json exists
    (the old one until the single exchange, the new one after it)."""
    out = tmp_path / "gen" / "arm"
    write_atomically(out, FILES)                  # first write: one rename
    seen = []

    def checked(fn):
        def wrapper(*a, **k):
            r = fn(*a, **k)
            seen.append((fn.__name__, (out / "manifest.json").is_file()))
            return r
        return wrapper
    import derive.outdir as g
    for name in ("replace", "rename", "rmdir"):
        monkeypatch.setattr(os, name, checked(getattr(os, name)))
    monkeypatch.setattr(g, "exchange", checked(g.exchange))
    for k in range(3):
        write_atomically(out, dict(FILES, **{"manifest.json": f'{{"k": {k}}}\n'}))
        assert json.loads((out / "manifest.json").read_text()) == {"k": k}
    assert seen and all(ok for _, ok in seen), seen
    assert sorted(p.name for p in out.parent.iterdir()) == ["arm"]   # nothing left over


READER = """
import os, sys, time
path, stop = sys.argv[1], sys.argv[2]
reads = misses = 0
while not os.path.exists(stop):
    for _ in range(200):
        try:
            with open(path, "rb") as f:
                f.read()
        except FileNotFoundError:
            misses += 1
        reads += 1
print(reads, misses)
"""


def test_reader_never_misses_a_file_during_swaps(tmp_path):
    """Item 9: a reader polling out/manifest.json in another process while out/ is
    replaced 300 times never gets FileNotFoundError (two renames did: 3 in 815k reads
    over 10 derives)."""
    out = tmp_path / "gen" / "arm"
    write_atomically(out, FILES)
    stop = tmp_path / "stop"
    rd = subprocess.Popen([sys.executable, "-c", READER, str(out / "manifest.json"), str(stop)],
                          stdout=subprocess.PIPE, text=True)
    try:
        time.sleep(0.2)
        for k in range(300):
            write_atomically(out, dict(FILES, **{"manifest.json": f"{k}\n"}))
    finally:
        stop.write_text("")
        reads, misses = map(int, rd.communicate(timeout=60)[0].split())
    assert reads > 1000 and misses == 0, (reads, misses)


def test_first_write_and_plain_directory_target(tmp_path):
    """The committed generated/tachi_dd3 is a plain directory: it is exchanged in place and
    stays a plain directory (no symlink scheme); a missing target is created by one rename."""
    out = tmp_path / "arm"
    write_atomically(out, {"x.txt": "1\n"})
    assert out.is_dir() and not out.is_symlink()
    write_atomically(out, {"y.txt": "2\n"})
    assert out.is_dir() and not out.is_symlink() and [p.name for p in out.iterdir()] == ["y.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["arm"]


# ---------------------------------------------------------------- item 12

def test_byte_order_mark_in_arm_file_and_urdf(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + GOOD.encode())
    assert load_arm(p).name == "tachi_dd3"
    rc, _, err = run_main(p, "--check", "--quiet")
    assert rc == 1 and "Traceback" not in err        # differs only in the sha256 of the bytes
    u = tmp_path / "bom.urdf"
    u.write_bytes(b"\xef\xbb\xbf" + URDF_ONE.format(com="0.2 0 0", mass="1.0", ixx="0.001",
                                                   xyz="0 0 0.1").encode())
    assert load_arm(u, tip="l1").n == 1
    ux = tmp_path / "bomx.urdf"
    ux.write_bytes(b"\xef\xbb\xbf<?xml version=\"1.0\"?>\n" + u.read_bytes()[3:])
    assert load_arm(ux, tip="l1").n == 1
    # an arm file over a URDF, both with a BOM
    o = tmp_path / "over.toml"
    o.write_bytes(b"\xef\xbb\xbf" + b'[arm]\nurdf = "bom.urdf"\ntip = "l1"\n'
                  b'[end_effector]\npoint = [0.1, 0.0, 0.0]\n')
    assert load_arm(o).n == 1


def test_bom_alone_or_in_the_middle_is_an_error_not_a_traceback(tmp_path):
    p = tmp_path / "mid.toml"
    p.write_bytes(GOOD.encode().replace(b"[end_effector]", b"\xef\xbb\xbf[end_effector]"))
    with pytest.raises(ArmFileError) as e:
        load_arm(p)
    assert "TOML syntax error" in str(e.value)


# ---------------------------------------------------------------- Ctrl-C, Makefile

def test_ctrl_c_exits_130_with_one_line(tmp_path, default_sigint):
    """SIGINT during a long derive: exit code 130, one line, no traceback, nothing written.
    The child starts with the default SIGINT handler (default_sigint), also when the suite
    runs with SIGINT ignored (nohup, a background job)."""
    from derive.random_arm import random_arm
    from derive.armwrite import resolved_arm_text
    p = tmp_path / "slow.toml"
    p.write_text(resolved_arm_text(random_arm(np.random.default_rng(3), 6, name="slow6")))
    proc = subprocess.Popen([*default_sigint, "-m", "derive", str(p), "--formulation", "closed",
                             "--out", str(tmp_path / "gen")], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stderr.readline()                  # "derive: model (closed form) ..." at 1 s
    assert "model (closed form)" in line, line
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (proc.returncode, err)
    assert err.strip().splitlines() == ["derive: interrupted"], err
    assert not (tmp_path / "gen" / "slow6").exists()
    assert not any(q.name.startswith(".slow6") for q in (tmp_path / "gen").glob(".*")) \
        if (tmp_path / "gen").exists() else True


def test_make_derive_with_spaces_in_the_path(tmp_path):
    """`make derive ARM="a b.toml"`: the Makefile quotes its variables."""
    d = tmp_path / "my arms"
    d.mkdir()
    p = d / "a b.toml"
    p.write_text(GOOD.replace('name = "tachi_dd3"', 'name = "spaced"'))
    gen = tmp_path / "gen dir"
    r = subprocess.run(["make", "-s", "-o", ".venv/.installed", "derive", f"ARM={p}",
                        f"GENERATED={gen}", f"PY={sys.executable}"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (gen / "spaced" / "spaced.py").is_file()
    regen = [ln for ln in (gen / "spaced" / "spaced.py").read_text().splitlines()
             if ln.startswith("# Regenerate with:")]
    rel = os.path.relpath(p, gen / "spaced")        # outside the checkout: relative
    assert regen == [f"# Regenerate with: make derive ARM='{rel}'"], regen


def test_fallback_without_exchange_still_replaces_whole(tmp_path, monkeypatch):
    """Where renameat2 is unavailable (exchange() -> False): the documented two renames,
    the new content in place, nothing left over."""
    import derive.outdir as g
    monkeypatch.setattr(g, "exchange", lambda a, b: False)
    out = tmp_path / "arm"
    write_atomically(out, {"x.txt": "1\n"})
    write_atomically(out, {"y.txt": "2\n"})
    assert [p.name for p in out.iterdir()] == ["y.txt"] and (out / "y.txt").read_text() == "2\n"
    assert [p.name for p in tmp_path.iterdir()] == ["arm"]
