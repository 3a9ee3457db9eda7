"""The hand-written C step core (runtime/c/step_core.{h,c}) on its own, and its copies.

* The core compiles alone, warning-free under -std=c99 -Wall -Wextra -pedantic -Werror, in
  double and float and in every combination of its option macros.
* Its example instance (step_core_example.h) uses the real fault and configuration codes.
* The generated <arm>_step.h / .c carry it verbatim but for the STEP_LIT literals, and the
  preprocessed token streams of source and copy are the same.
* The hand-written config and status structs agree, field by field and offset by offset,
  with the ctypes layouts built from derive.backends.cstep.CONFIG_FIELDS / STATUS_FIELDS.
* The core's parameters do not leak out of <arm>_step.h.
"""
from __future__ import annotations

import itertools
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from cstep_binding import CONFIG_FIELDS, STATUS_FIELDS, step_config_struct, step_status_struct  # noqa: E402
from derive.backends.cstep import core_sources, instantiate_core  # noqa: E402
from runtime import config_rules, faults  # noqa: E402

CORE = ROOT / "runtime" / "c"
GEN = ROOT / "generated" / "tachi_dd3"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"]
OPTIONS = ("-DSTEP_NO_UNIFIED", "-DSTEP_NO_ERROR_ZEROING")


def _gcc(args, cwd, **kw):
    return subprocess.run(["gcc", *args], cwd=cwd, capture_output=True, text=True, timeout=120,
                          **kw)


@pytest.mark.parametrize("scalar", ["double", "float"])
@pytest.mark.parametrize("opts", [c for k in range(3) for c in itertools.combinations(OPTIONS, k)],
                         ids=lambda c: "+".join(o[7:] for o in c) or "all")
def test_core_compiles_alone(tmp_path, scalar, opts):
    extra = ["-DSTEP_FLOAT=1", "-Wdouble-promotion", "-Wfloat-conversion"] if scalar == "float" else []
    for opt in ("-O0", "-O2"):
        r = _gcc([*STRICT, *extra, *opts, opt, "-c", str(CORE / "step_core.c"),
                  "-o", str(tmp_path / "core.o")], CORE)
        assert r.returncode == 0, r.stderr


def test_core_refuses_an_undefined_code(tmp_path):
    """The compile check can fail: a fault code the example does not define is an error."""
    src = (CORE / "step_core.c").read_text().replace("STEP_CODE(FAULT_ENCODER_JUMP)",
                                                     "STEP_CODE(FAULT_NO_SUCH_CODE)", 1)
    (tmp_path / "step_core.c").write_text(src)
    for name in ("step_core.h", "step_core_example.h"):
        (tmp_path / name).write_text((CORE / name).read_text())
    r = _gcc([*STRICT, "-c", "step_core.c", "-o", "core.o"], tmp_path)
    assert r.returncode != 0 and "FAULT_NO_SUCH_CODE" in r.stderr


def test_example_codes_are_the_runtime_tables():
    text = (CORE / "step_core_example.h").read_text()
    found = dict((k, int(v)) for k, v in re.findall(r"STEP_CORE_(\w+) = (\d+)", text))
    for name, code in found.items():
        if name.startswith("FAULT_"):
            assert getattr(faults, name) == code, name
        elif name.startswith("CONFIG_"):
            want = 0 if name == "CONFIG_OK" else config_rules.CONFIG_CODES[name[7:].lower()
                                                                     if name[7:] not in ("M", "K", "B", "X_HOLD")
                                                                     else name[7:].replace("HOLD", "hold")]
            assert want == code, name
    # every code the core names is one the example defines (and so one of the tables')
    used = set(re.findall(r"STEP_CODE\((\w+)\)", (CORE / "step_core.c").read_text()
                          + (CORE / "step_pose.c").read_text()))
    assert used - {"STEP_INPUT_LIMIT", "x"} <= set(found), used - set(found)
    assert f"{faults.INPUT_LIMIT}LL" in text


@pytest.mark.parametrize("name, generated", [("step_core.h", "tachi_dd3_step.h"),
                                             ("step_core.c", "tachi_dd3_step.c")])
def test_generated_files_carry_the_core(name, generated):
    core = instantiate_core(core_sources()[name], "double")
    text = (GEN / generated).read_text()
    begin, end = f"/* ---- BEGIN {name} (runtime/c/{name}, verbatim) ---- */\n", \
        f"/* ---- END {name} ---- */"
    assert text[text.index(begin) + len(begin):text.index(end)] == core


@pytest.mark.parametrize("scalar", ["double", "float"])
def test_literal_substitution_keeps_the_tokens(tmp_path, scalar):
    """instantiate_core only writes out STEP_LIT(x): gcc -E of both gives the same tokens."""
    src = core_sources()["step_core.c"]
    (tmp_path / "a.c").write_text(src)
    (tmp_path / "b.c").write_text(instantiate_core(src, scalar))
    assert "STEP_LIT(1.0)" in src and "STEP_LIT(1.0)" not in (tmp_path / "b.c").read_text()
    lit = "x##f" if scalar == "float" else "x"
    defs = ["-DSTEP_N=3", f"-DSTEP_FLOAT={int(scalar == 'float')}", f"-DSTEP_LIT(x)={lit}"]
    out = []
    for f in ("a.c", "b.c"):
        r = _gcc(["-E", "-P", *defs, f], tmp_path)
        assert r.returncode == 0, r.stderr
        out.append(r.stdout.split())
    assert out[0] == out[1]


def _offsets_program(header, fields, type_name, n):
    lines = [f'#include "{header}"', "#include <stddef.h>", "#include <stdio.h>", "int main(void)",
             "{", f'    printf("size %lu\\n", (unsigned long)sizeof({type_name}));']
    for name in fields:
        lines.append(f'    printf("{name} %lu\\n", (unsigned long)offsetof({type_name}, {name}));')
    lines += ["    return 0;", "}"]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("what", ["config", "status"])
def test_struct_layouts_match_the_field_tables(tmp_path, what):
    for f in ("tachi_dd3.h", "tachi_dd3_step.h"):
        (tmp_path / f).write_text((GEN / f).read_text())
    table = CONFIG_FIELDS if what == "config" else STATUS_FIELDS
    names = [row[0] for row in table]
    (tmp_path / "off.c").write_text(_offsets_program("tachi_dd3_step.h", names,
                                                     f"tachi_dd3_step_{what}", 3))
    r = _gcc([*STRICT, "-o", "off", "off.c"], tmp_path)
    assert r.returncode == 0, r.stderr
    got = dict(line.split() for line in subprocess.run(
        ["./off"], cwd=tmp_path, capture_output=True, text=True, check=True).stdout.splitlines())
    S = step_config_struct(3) if what == "config" else step_status_struct()
    import ctypes
    assert int(got.pop("size")) == ctypes.sizeof(S)
    assert {k: int(v) for k, v in got.items()} == {name: getattr(S, name).offset for name in names}


def test_core_parameters_do_not_leak(tmp_path):
    for f in ("tachi_dd3.h", "tachi_dd3_step.h"):
        (tmp_path / f).write_text((GEN / f).read_text())
    (tmp_path / "user.c").write_text(
        '#include "tachi_dd3_step.h"\n'
        "#if defined(STEP_N) || defined(STEP_REAL) || defined(STEP_NAME)\n#error leaked\n#endif\n"
        "#define STEP_N 7   /* the user's own macro of that name is fine */\n"
        "int main(void) { tachi_dd3_step_state s; (void)s; return STEP_N - 7; }\n")
    r = _gcc([*STRICT, "-o", "user", "user.c"], tmp_path)
    assert r.returncode == 0, r.stderr
