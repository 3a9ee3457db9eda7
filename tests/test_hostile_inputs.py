"""Hostile inputs, round two (the second safety review): bounded resources and nothing
overwritten or misdirected by accident.

Tests that could exhaust memory or CPU if the bound were missing run the command in a
child process under resource.setrlimit (address space and CPU seconds), never unbounded.
"""
from __future__ import annotations

import json
import multiprocessing
import os
import resource
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st
from sweeps import examples  # noqa: E402  (make test: a fifth; make test-all: all)

from derive.armfile import MAX_JOINTS, ArmFileError
from derive.armload import load_arm
from derive.generate import ROOT, generate
from derive.safe_io import capped, xsd_double, xsd_doubles

GOOD_ARM = (ROOT / "arms" / "tachi_dd3.toml").read_text()
MEM_LIMIT = 2 << 30          # bytes of address space for a child (imports take ~0.3 GB)
CPU_LIMIT = 60               # CPU seconds for a child


def _limits(mem=MEM_LIMIT, cpu=CPU_LIMIT):
    def apply():
        resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
        resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu))
    return apply


def bounded(args, cwd=ROOT, env=None, mem=MEM_LIMIT, cpu=CPU_LIMIT, timeout=120):
    """Run `python args...` in a child under the memory and CPU limits."""
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run([sys.executable, *map(str, args)], cwd=cwd, env=e,
                          capture_output=True, text=True, timeout=timeout,
                          preexec_fn=_limits(mem, cpu))


def one_error_line(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr[-2000:])
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("derive: ")]
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr[-3000:]
    for nd in needles:
        assert nd in lines[0], lines[0]
    return lines[0]


def urdf_chain(names, mass="1.0", effort="10", extra="", n_links=None):
    """A serial URDF: links l0..ln, revolute joints `names` (l_k -> l_k+1)."""
    out = ['<?xml version="1.0"?>', '<robot name="chain">']
    for k in range(len(names) + 1):
        out.append(f'<link name="l{k}"><inertial><origin xyz="0.1 0 0"/><mass value="{mass}"/>'
                   '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'
                   '</inertial></link>')
    for k, n in enumerate(names):
        out.append(f'<joint name="{n}" type="revolute"><parent link="l{k}"/>'
                   f'<child link="l{k + 1}"/><origin xyz="0.2 0 0"/><axis xyz="0 0 1"/>'
                   f'<limit effort="{effort}" lower="-3" upper="3" velocity="2"/></joint>')
    out.append(extra)
    out.append("</robot>")
    return "\n".join(out) + "\n"


# ================================================================ bounded resources
def _device_inputs(tmp_path):
    """(name, argv for python, expected path in the message) for a device given as every
    kind of input."""
    zt = tmp_path / "zero.toml"
    zt.symlink_to("/dev/zero")
    zu = tmp_path / "zero.urdf"
    zu.symlink_to("/dev/zero")
    fifo = tmp_path / "fifo.urdf"
    os.mkfifo(fifo)
    over = tmp_path / "over.toml"
    over.write_text('[arm]\nname = "x"\nurdf = "zero.urdf"\ntip = "l1"\n')
    over_dev = tmp_path / "over_dev.toml"
    over_dev.write_text('[arm]\nname = "x"\nurdf = "/dev/zero"\ntip = "l1"\n')
    gen = tmp_path / "gen"
    return [
        ("arm file -> /dev/zero", ["-m", "derive", zt, "--out", gen]),
        ("/dev/zero", ["-m", "derive", "/dev/zero", "--out", gen]),
        ("URDF -> /dev/zero", ["-m", "derive", zu, "--tip", "l1", "--out", gen]),
        ("URDF FIFO", ["-m", "derive", fifo, "--tip", "l1", "--out", gen]),
        ("[arm] urdf -> /dev/zero", ["-m", "derive", over, "--out", gen]),
        ("[arm] urdf = /dev/zero", ["-m", "derive", over_dev, "--out", gen]),
    ]


def test_devices_fifos_and_links_to_them_are_refused_unread(tmp_path):
    for what, argv in _device_inputs(tmp_path):
        r = bounded(argv, timeout=60)
        one_error_line(r, "not a regular file")
        assert not (tmp_path / "gen").exists(), what


def test_manifest_and_log_devices_are_refused_unread(tmp_path):
    from test_identification_safety import setup
    arm, man = setup(tmp_path)
    (tmp_path / "zero.csv").symlink_to("/dev/zero")
    man.write_text(man.read_text().replace('file = "swing.csv"', 'file = "zero.csv"'))
    out = tmp_path / "o.toml"
    r = bounded(["-m", "derive.identification", "--logs", man, "--arm", arm, "--out", out,
                 "--boot", "0"], timeout=90)          # the link leads out of the folder
    one_error_line(r, "zero.csv", "outside the manifest's folder")
    r = bounded(["-m", "derive.identification", "--logs", man, "--arm", arm, "--out", out,
                 "--boot", "0", "--allow-outside"], timeout=90)
    one_error_line(r, "zero.csv", "not a regular file")
    zm = tmp_path / "zm.toml"
    zm.symlink_to("/dev/zero")
    r = bounded(["-m", "derive.identification", "--logs", zm, "--arm", arm, "--out", out],
                timeout=90)
    one_error_line(r, "not a regular file")
    assert not out.exists()


def test_the_size_cap_is_stated_and_overridable(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text(GOOD_ARM + "\n" + ("# padding " * 100 + "\n") * 2200)    # ~2.2 MiB
    env = {"TACHI_MAX_FILE_MB": "1"}
    r = bounded(["-m", "derive", big, "--check", "--out", tmp_path / "g"], env=env)
    one_error_line(r, "larger than the 1 MiB limit", "TACHI_MAX_FILE_MB")
    os.environ.pop("TACHI_MAX_FILE_MB", None)
    assert load_arm(big).name == "tachi_dd3"        # the default cap (16 MiB) takes it


def test_a_csv_log_above_its_cap_is_one_line(tmp_path):
    from test_identification_safety import setup
    arm, man = setup(tmp_path)
    csv = tmp_path / "swing.csv"
    with open(csv, "a") as f:            # about 1.5 MiB of valid-looking extra rows
        f.write("".join(f"{100 + k * 0.005:.3f},0\n" for k in range(150_000)))
    r = bounded(["-m", "derive.identification", "--logs", man, "--arm", arm, "--out",
                 tmp_path / "o.toml"], env={"TACHI_MAX_LOG_MB": "1"})
    one_error_line(r, "swing.csv", "larger than the 1 MiB limit", "TACHI_MAX_LOG_MB")


def test_memory_error_is_one_line_and_exit_2(tmp_path):
    """A 3 GB (sparse) arm file with the cap lifted: the read runs out of the child's
    1.2 GB address space; the CLI says so on one line and exits 2."""
    huge = tmp_path / "huge.toml"
    with open(huge, "wb") as f:
        f.truncate(3 << 30)
    r = bounded(["-m", "derive", huge, "--out", tmp_path / "g"], mem=1200 << 20,
                env={"TACHI_MAX_FILE_MB": "100000"})
    one_error_line(r, "out of memory")


def test_deep_toml_is_one_line(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 2000 + "]" * 2000 + "\n")
    r = bounded(["-m", "derive", deep, "--out", tmp_path / "g"])
    one_error_line(r, "deep.toml", "nested too deeply")
    with pytest.raises(ArmFileError, match="nested too deeply"):
        load_arm(deep)


def test_deep_csv_header_and_manifest_are_one_line(tmp_path):
    from test_identification_safety import setup
    arm, man = setup(tmp_path)
    csv = tmp_path / "swing.csv"
    csv.write_text("# deep = " + "[" * 3000 + "]" * 3000 + "\n" + csv.read_text())
    r = bounded(["-m", "derive.identification", "--logs", man, "--arm", arm, "--out",
                 tmp_path / "o.toml"])
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-3000:]
    assert "nested too deeply" in r.stderr
    man.write_text("x = " + "{a = " * 2000 + "1" + "}" * 2000 + "\n")
    r = bounded(["-m", "derive.identification", "--logs", man, "--arm", arm, "--out",
                 tmp_path / "o.toml"])
    one_error_line(r, "nested too deeply")


def test_a_nul_byte_in_a_path_is_one_line(tmp_path):
    p = tmp_path / "nul.toml"
    p.write_text('[arm]\nname = "x"\nurdf = "a\\u0000b.urdf"\ntip = "l1"\n')
    r = bounded(["-m", "derive", p, "--out", tmp_path / "g"])
    one_error_line(r, "NUL byte")
    from test_identification_safety import setup
    arm, man = setup(tmp_path)
    man.write_text(man.read_text().replace('file = "swing.csv"', 'file = "sw\\u0000ing.csv"'))
    r = bounded(["-m", "derive.identification", "--logs", man, "--arm", arm, "--out",
                 tmp_path / "o.toml"])
    one_error_line(r, "NUL byte")


def test_joint_count_limit_arm_file(tmp_path):
    joint = GOOD_ARM[GOOD_ARM.index("[[joint]]"):GOOD_ARM.index("[[joint]]", GOOD_ARM.index("[[joint]]") + 1)]
    body = GOOD_ARM[:GOOD_ARM.index("[[joint]]")] + "".join(
        joint.replace('name = "', f'name = "k{k}_', 1) for k in range(MAX_JOINTS + 1)) \
        + GOOD_ARM[GOOD_ARM.index("[end_effector]"):]
    p = tmp_path / "many.toml"
    p.write_text(body)
    with pytest.raises(ArmFileError) as e:
        load_arm(p)
    assert e.value.problems == [f"{p}: {MAX_JOINTS + 1} joints: at most {MAX_JOINTS} are "
                                "supported (the derivation's memory and time grow steeply "
                                "with the number of joints)"]


def test_a_10000_link_chain_is_refused_quickly(tmp_path):
    p = tmp_path / "long.urdf"
    p.write_text(urdf_chain([f"j{k}" for k in range(10_000)]))
    r = bounded(["-m", "derive", p, "--tip", "l10000", "--out", tmp_path / "g"], cpu=30)
    one_error_line(r, "10000 joints: at most 64")


def test_1000_undeclared_links_cost_no_minutes_and_stay_short(tmp_path):
    """1,000 joints naming undeclared links: did-you-mean hints for the first few only
    (each compares against every link), and the problem list is capped."""
    extra = "\n".join(f'<joint name="x{k}" type="fixed"><parent link="l0"/>'
                      f'<child link="ghost_link_{k}"/></joint>' for k in range(1000))
    links = "\n".join(f'<link name="ghost_lnk_{k}"/>' for k in range(1000))
    p = tmp_path / "ghosts.urdf"
    p.write_text(urdf_chain(["j0", "j1"], extra=extra + "\n" + links))
    r = bounded(["-m", "derive", p, "--tip", "l2", "--out", tmp_path / "g"], cpu=20)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
    lines = r.stderr.splitlines()
    assert len(lines) == 51 and lines[-1] == "error: ... and 950 more problems", lines[-3:]
    assert sum("did you mean" in ln for ln in lines) == 10


def test_a_leaf_links_error_is_capped(tmp_path):
    extra = "\n".join(f'<link name="leaf_{k:05d}"/><joint name="f{k}" type="fixed">'
                      f'<parent link="l0"/><child link="leaf_{k:05d}"/></joint>'
                      for k in range(20_000))
    p = tmp_path / "leaves.urdf"
    p.write_text(urdf_chain(["j0"], extra=extra))
    r = bounded(["-m", "derive", p, "--out", tmp_path / "g"])
    line = one_error_line(r, "no tip link given", "and 19991 more")
    assert len(line) < 1000


def test_capped():
    assert capped(range(3)) == "0, 1, 2"
    assert capped(range(25), n=2) == "0, 1, and 23 more"


# ================================================================ nothing overwritten
def _write_arm(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "derive", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_write_arm_onto_the_urdf_or_the_overlay_is_refused(tmp_path):
    u = tmp_path / "r.urdf"
    u.write_text(urdf_chain(["a", "b"]))
    over = tmp_path / "over.toml"
    over.write_text('[arm]\nname = "over"\nurdf = "r.urdf"\ntip = "l2"\n')
    link = tmp_path / "link.urdf"
    link.symlink_to(u)
    before = {p: p.read_bytes() for p in (u, over)}
    for args in ([u, "--tip", "l2", "--write-arm", u],
                 [u, "--tip", "l2", "--write-arm", tmp_path / "." / "r.urdf"],
                 [link, "--tip", "l2", "--write-arm", u],
                 [over, "--write-arm", over],
                 [over, "--write-arm", u]):
        r = _write_arm(*args)
        one_error_line(r, "--write-arm is the")
    assert {p: p.read_bytes() for p in before} == before
    r = _write_arm(over, "--write-arm", tmp_path / "resolved.toml")
    assert r.returncode == 0, r.stderr


@settings(max_examples=examples(25), deadline=None)
@given(st.lists(st.sampled_from([".", "sub/..", "sub/./..", "sub/../sub/.."]), max_size=4),
       st.sampled_from(["plain", "symlink", "hardlink"]))
def test_property_every_spelling_of_an_input_is_refused_as_output(tmp_path_factory, hops, how):
    """--write-arm and identification's --out refuse an output that names an input
    through any mix of ./, sub/.., a symbolic or a hard link; the input is unchanged."""
    from types import SimpleNamespace
    from derive.__main__ import main
    from derive.identification.cli import _preflight
    d = tmp_path_factory.mktemp("p")
    (d / "sub").mkdir()
    arm = d / "arm.toml"
    arm.write_text(GOOD_ARM)
    target = d / "/".join([*hops, "arm.toml"])
    if how == "symlink":
        (d / "sub" / "ln.toml").symlink_to(target)
        target = d / "sub" / "ln.toml"
    elif how == "hardlink":
        os.link(arm, d / "sub" / "hard.toml")
        target = d / "sub" / "hard.toml"
    assert main([str(arm), "--write-arm", str(target), "--quiet"]) == 2
    assert arm.read_text() == GOOD_ARM
    pre = _preflight(SimpleNamespace(out=str(target), arm=str(arm), logs=str(d / "m.toml"),
                                     plots=None))
    assert any("same file as --arm" in p for p in pre), pre
    assert main([str(arm), "--write-arm", str(d / "sub" / "new.toml"), "--quiet"]) == 0


def test_identification_out_onto_an_existing_file_needs_force(tmp_path):
    from test_identification_badlogs import run_cli
    from test_identification_safety import setup
    arm, man = setup(tmp_path)
    other = tmp_path / "other_arm.toml"
    other.write_text(GOOD_ARM)
    r = run_cli("--logs", man, "--arm", arm, "--out", other, "--boot", "0", "--no-suggest")
    assert r.returncode == 2 and "--out exists; pass --force" in r.stderr, r.stderr
    assert other.read_text() == GOOD_ARM
    r = run_cli("--logs", man, "--arm", arm, "--out", other, "--boot", "0", "--no-suggest",
                "--force")
    assert r.returncode == 0, r.stderr
    assert other.read_text() != GOOD_ARM


def test_manifest_files_outside_its_folder_are_refused_and_never_echoed(tmp_path):
    from test_identification_badlogs import run_cli
    from test_identification_safety import setup
    secret = tmp_path / "secret"
    secret.write_text("-----BEGIN OPENSSH PRIVATE KEY-----\nb3BlbnNzaC1rZXktdjEAAAAA\n")
    d = tmp_path / "campaign"
    d.mkdir()
    arm, man = setup(d)
    (d / "inside_link.csv").symlink_to(secret)
    for ref in (str(secret), "../secret", "inside_link.csv"):
        man.write_text(man.read_text().split("file = ")[0] + f"file = {json.dumps(ref)}\n"
                       + "\n".join(man.read_text().split("file = ")[1].splitlines()[1:]) + "\n")
        r = run_cli("--logs", man, "--arm", arm, "--out", d / "o.toml", "--boot", "0")
        assert r.returncode == 2 and "outside the manifest's folder" in r.stderr, r.stderr
        assert "--allow-outside" in r.stderr and "BEGIN" not in r.stderr + r.stdout
    # allowed: read, but its content is not quoted (columns are named, rows numbered)
    r = run_cli("--logs", man, "--arm", arm, "--out", d / "o.toml", "--boot", "0",
                "--allow-outside")
    assert r.returncode == 2, r.stderr
    assert "BEGIN" not in r.stderr + r.stdout and "b3Bl" not in r.stderr + r.stdout, r.stderr
    assert "not column names" in r.stderr, r.stderr


def test_overlay_names_match_exactly_first_and_ambiguity_is_refused(tmp_path):
    u = tmp_path / "r.urdf"
    u.write_text(urdf_chain(["a b", "a_b"]))
    over = tmp_path / "over.toml"
    over.write_text('[arm]\nname = "over"\nurdf = "r.urdf"\ntip = "l2"\n\n'
                    '[[joint]]\nname = "a_b"\ntorque_limit = 3.0\n')
    arm = load_arm(over)
    assert [j.torque_limit for j in arm.joints] == [10.0, 3.0]      # on 'a_b', not 'a b'
    over.write_text(over.read_text().replace('"a_b"', '"a b"'))
    assert [j.torque_limit for j in load_arm(over).joints] == [3.0, 10.0]
    # 'a b' and 'a-b' both normalise to 'a_b': that name is ambiguous
    u.write_text(urdf_chain(["a b", "a-b"]))
    over.write_text(over.read_text().replace('"a b"', '"a_b"'))
    with pytest.raises(ArmFileError, match="'a_b' is ambiguous: URDF joints 'a b', 'a-b'"):
        load_arm(over)
    over.write_text(over.read_text().replace('"a_b"', '"a-b"'))
    assert [j.torque_limit for j in load_arm(over).joints] == [10.0, 3.0]


@pytest.mark.parametrize("attr, value", [("mass", "1_5"), ("effort", "1_000"),
                                         ("mass", "\u0663"), ("mass", "1e1_0"),
                                         ("effort", "\uff11\uff10"), ("mass", "infinity"),
                                         ("mass", "0x10")])
def test_non_urdf_numbers_are_refused(tmp_path, attr, value):
    u = tmp_path / "r.urdf"
    u.write_text(urdf_chain(["a", "b"], **{attr: value}))
    with pytest.raises(ArmFileError, match="must be a number"):
        load_arm(u, tip="l2")


_digits = st.text("0123456789", min_size=1, max_size=6)
_number = st.builds(lambda s, i, f, e: s + i + f + e, st.sampled_from(["", "+", "-"]), _digits,
                    st.one_of(st.just(""), _digits.map(lambda d: "." + d)),
                    st.one_of(st.just(""), st.builds(lambda c, s, d: c + s + d,
                                                     st.sampled_from("eE"),
                                                     st.sampled_from(["", "+", "-"]),
                                                     st.text("0123456789", min_size=1,
                                                             max_size=2))))


@settings(max_examples=examples(300), deadline=None)
@given(_number, st.sampled_from(["", " ", "\t", "\n "]))
def test_property_xsd_numbers_are_read_as_python_reads_them(text, pad):
    assert xsd_double(pad + text + pad) == float(text)
    assert xsd_doubles(f"{text} {text}") == [float(text)] * 2


@settings(max_examples=examples(300), deadline=None)
@given(_number, st.integers(0, 8), st.sampled_from(["_", "\u0663", "\uff11", "\u00a0", "x",
                                                    "\u0967", "\u2009"]))
def test_property_anything_else_is_not_a_number(text, at, bad):
    k = min(at, len(text))
    s = text[:k] + bad + text[k:]
    assert xsd_double(s) is None
    assert xsd_doubles(s + " 1") is None


# ================================================================ generated/<arm>
def _gen(root):
    return generate(ROOT / "arms" / "tachi_dd3.toml", out_root=root, force=True)


def test_generated_folder_as_link_file_or_with_user_files_is_refused(tmp_path):
    from derive.generate import OverwriteError
    real = tmp_path / "real"
    real.mkdir()
    root = tmp_path / "gen"
    root.mkdir()
    (root / "tachi_dd3").symlink_to(real)
    with pytest.raises(OverwriteError, match="is a symbolic link"):
        _gen(root)
    assert (root / "tachi_dd3").is_symlink() and not list(real.iterdir())
    assert sorted(p.name for p in root.iterdir()) == ["tachi_dd3"]      # no .old-* left
    (root / "tachi_dd3").unlink()
    (root / "tachi_dd3").write_text("my notes")
    with pytest.raises(OverwriteError, match="is a file"):
        _gen(root)
    assert (root / "tachi_dd3").read_text() == "my notes"
    (root / "tachi_dd3").unlink()
    _gen(root)
    (root / "tachi_dd3" / "calibration.txt").write_text("keep me")
    with pytest.raises(OverwriteError, match="did not write: calibration.txt"):
        _gen(root)
    assert (root / "tachi_dd3" / "calibration.txt").read_text() == "keep me"
    assert sorted(p.name for p in root.iterdir()) == ["tachi_dd3"]
    r = _write_arm(ROOT / "arms" / "tachi_dd3.toml", "--out", root, "--force")
    one_error_line(r, "calibration.txt")
    (root / "tachi_dd3" / "calibration.txt").unlink()
    # what the toolchain itself keeps there is no user file: the C backend's build folder
    # (derive.cbuild) and the fingerprint stamp never block a regeneration
    from runtime.clib import BUILD_DIR
    (root / "tachi_dd3" / BUILD_DIR).mkdir(exist_ok=True)
    (root / "tachi_dd3" / BUILD_DIR / "libtachi_dd3.so").write_bytes(b"\x7fELF")
    _gen(root)
    assert (root / "tachi_dd3" / "manifest.json").is_file()


def _first_writer(root, files, barrier):
    from derive.generate import write_output          # what generate() writes with
    barrier.wait()
    write_output(Path(root) / "arm", files)


def test_simultaneous_first_time_writers_take_turns(tmp_path):
    """Three processes create the same fresh folder at the same moment, 30 times: every
    one succeeds and the folder is whole (without the lock, write_atomically alone fails
    with ENOTEMPTY in some rounds: 1 of 15 measured on 2 loaded cores, ~15 % reported)."""
    ctx = multiprocessing.get_context("fork")
    files = {f"f{k}.txt": "x" * 10_000 for k in range(20)}
    files["manifest.json"] = json.dumps({"files": sorted(files)})
    for rnd in range(30):
        root = tmp_path / f"r{rnd}"
        barrier = ctx.Barrier(3)
        procs = [ctx.Process(target=_first_writer, args=(str(root), files, barrier))
                 for _ in range(3)]
        for p in procs:
            p.start()
        for p in procs:
            p.join(60)
        assert [p.exitcode for p in procs] == [0, 0, 0], rnd
        assert sorted(os.listdir(root)) == ["arm"]
        assert sorted(os.listdir(root / "arm")) == sorted(files)


def test_generate_takes_the_lock(tmp_path, monkeypatch):
    from derive import outdir
    taken = []
    real = outdir.lock

    def spy(root):
        taken.append(Path(root))
        return real(root)

    monkeypatch.setattr(outdir, "lock", spy)
    res = _gen(tmp_path / "gen")
    assert taken == [tmp_path / "gen"] and res.out_dir.is_dir()


# ================================================================ Makefile, paths
def test_makefile_variables_never_reach_a_shell(tmp_path):
    """No ", $, ` or ' in ARM, TIP, GENERATED, LOGS or OUT runs a command."""
    none = f"ARM={tmp_path / 'none.toml'}"
    cases = [("derive", ['ARM=x"; touch PWNED; ".toml']), ("derive", ["ARM=$(shell touch PWNED)"]),
             ("derive", ["ARM=x'; touch PWNED; '"]), ("derive", [none, "TIP=`touch PWNED`"]),
             ("derive", [none, "GENERATED=$$(touch PWNED)"]),
             ("derive-symbolic", ['ARM=x"; touch PWNED; "']),
             ("identify", ["ARM=a.toml", "OUT=o.toml", 'LOGS=x"; touch PWNED; "']),
             ("identify", ["ARM=a.toml", "LOGS=l.toml", "OUT=$(shell touch PWNED)"])]
    for target, args in cases:
        r = subprocess.run(["make", "-s", "-C", str(ROOT), "-o", ".venv/.installed", target,
                            *args, f"PY={sys.executable}"], cwd=tmp_path, capture_output=True,
                           text=True, timeout=120)
        assert r.returncode != 0, (target, args)
        assert not (tmp_path / "PWNED").exists() and not (ROOT / "PWNED").exists(), args


def test_paths_outside_the_checkout_are_recorded_relative_to_the_output(tmp_path):
    d = tmp_path / "work"
    (d / "arms").mkdir(parents=True)
    (d / "arms" / "mine.toml").write_text(GOOD_ARM.replace('name = "tachi_dd3"',
                                                           'name = "mine"'))
    r = subprocess.run([sys.executable, "-m", "derive", "arms/mine.toml", "--out", "gen",
                        "--quiet"], cwd=d, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr
    out = d / "gen" / "mine"
    for f in (f for f in out.iterdir() if f.is_file()):     # not the C build folder
        assert str(tmp_path) not in f.read_text(), f.name
    assert json.loads((out / "manifest.json").read_text())["arm_file"] == "../../arms/mine.toml"
    assert "from ../../arms/mine.toml" in (out / "mine.py").read_text()
    # regeneration over its own folder is fine (the ownership check reads the relative path)
    r = subprocess.run([sys.executable, "-m", "derive", str(d / "arms" / "mine.toml"), "--out",
                        str(d / "gen"), "--force", "--quiet"], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr


def test_write_arm_records_paths_relative_to_the_written_file(tmp_path):
    u = tmp_path / "r.urdf"
    u.write_text(urdf_chain(["a", "b"]))
    out = tmp_path / "out" / "arm.toml"
    out.parent.mkdir()
    r = _write_arm(u, "--tip", "l2", "--write-arm", out)
    assert r.returncode == 0, r.stderr
    text = out.read_text()
    assert str(tmp_path) not in text and "from ../r.urdf" in text, text[:400]
