"""The hand-written C step core (runtime/c/: step_core.h and the parts of
derive.backends.cstep.CORE_PARTS / POSE_PARTS) on its own, and its copies.

* Every part compiles alone, warning-free under -std=c99 -Wall -Wextra -pedantic -Werror,
  in double and float and in every combination of its option macros; no part is over 500
  lines.
* Its example instance (step_core_example.h) uses the real fault and configuration codes.
* The generated <arm>_step.h / .c carry it verbatim but for the STEP_LIT literals, every
  part in the fixed order and named with its sha256 in the header, and the preprocessed
  token streams of source and copy are the same.
* The hand-written config and status structs agree, field by field and offset by offset,
  with the ctypes layouts built from derive.backends.cstep.CONFIG_FIELDS / STATUS_FIELDS.
* The core's parameters do not leak out of <arm>_step.h.
"""
from __future__ import annotations

import hashlib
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
from derive.backends.cstep import CORE_PARTS, POSE_PARTS, core_sources, instantiate_core  # noqa: E402
from runtime import config_rules, faults  # noqa: E402

CORE = ROOT / "runtime" / "c"
GEN = ROOT / "generated" / "tachi_dd3"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"]
OPTIONS = ("-DSTEP_NO_UNIFIED", "-DSTEP_NO_ERROR_ZEROING", "-DSTEP_NO_POSE")
PARTS = [p for p in CORE_PARTS + POSE_PARTS if p.endswith(".c")]


def _gcc(args, cwd, **kw):
    return subprocess.run(["gcc", *args], cwd=cwd, capture_output=True, text=True, timeout=120,
                          **kw)


@pytest.mark.parametrize("scalar", ["double", "float"])
# every combination of the 3-D options, and the embedded step's (all three left out)
@pytest.mark.parametrize("opts", [c for k in range(3) for c in itertools.combinations(OPTIONS[:2], k)]
                         + [OPTIONS],
                         ids=lambda c: "+".join(o[7:] for o in c) or "all")
def test_core_compiles_alone(tmp_path, scalar, opts):
    """Each part on its own (one gcc call compiles them all, each to its own object)."""
    extra = ["-DSTEP_FLOAT=1", "-Wdouble-promotion", "-Wfloat-conversion"] if scalar == "float" else []
    for opt in ("-O0", "-O2") if not opts else ("-O2",):
        r = _gcc([*STRICT, *extra, *opts, opt, "-c", *(str(CORE / p) for p in PARTS)], tmp_path)
        assert r.returncode == 0, r.stderr
        assert sorted(f.name for f in tmp_path.glob("*.o")) == sorted(p[:-2] + ".o" for p in PARTS)


def test_core_parts_are_the_files_and_small():
    """Every hand-written C file of runtime/c/ is a part (or step_core.h / the example), and
    none is over 500 lines."""
    files = {f.name for f in CORE.iterdir() if f.suffix in (".c", ".h")}
    assert files == {"step_core.h", "step_core_example.h", *CORE_PARTS, *POSE_PARTS}
    for name in files:
        assert len((CORE / name).read_text().splitlines()) <= 500, name


def test_core_refuses_an_undefined_code(tmp_path):
    """The compile check can fail: a fault code the example does not define is an error."""
    src = (CORE / "step_estimate.c").read_text().replace("STEP_CODE(FAULT_ENCODER_JUMP)",
                                                         "STEP_CODE(FAULT_NO_SUCH_CODE)", 1)
    (tmp_path / "step_estimate.c").write_text(src)
    for name in ("step_core.h", "step_core_example.h", "step_internal.h"):
        (tmp_path / name).write_text((CORE / name).read_text())
    r = _gcc([*STRICT, "-c", "step_estimate.c", "-o", "core.o"], tmp_path)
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
    used = set(re.findall(r"STEP_CODE\((\w+)\)", "".join((CORE / p).read_text() for p in PARTS)))
    assert used - {"STEP_INPUT_LIMIT", "x"} <= set(found), used - set(found)
    assert f"{faults.INPUT_LIMIT}LL" in text


def _pasted(text, name):
    begin, end = f"/* ---- BEGIN {name} (runtime/c/{name}, verbatim) ---- */\n", \
        f"/* ---- END {name} ---- */"
    return text.index(begin), text[text.index(begin) + len(begin):text.index(end)]


def test_generated_files_carry_the_core():
    """<arm>_step.h carries step_core.h, <arm>_step.c every part of CORE_PARTS, verbatim (but
    for the literals), in that order, each named with its source's sha256 in the header."""
    core = core_sources()
    assert _pasted((GEN / "tachi_dd3_step.h").read_text(), "step_core.h")[1] == \
        instantiate_core(core["step_core.h"], "double")
    text = (GEN / "tachi_dd3_step.c").read_text()
    where = []
    for name in CORE_PARTS:
        at, body = _pasted(text, name)
        assert body == instantiate_core(core[name], "double"), name
        assert f" *   {name} {hashlib.sha256(core[name].encode()).hexdigest()}\n" in text, name
        where.append(at)
    assert where == sorted(where)
    assert "BEGIN step_pose.c" not in text          # tachi_dd3 has no pose space


@pytest.mark.parametrize("scalar", ["double", "float"])
def test_literal_substitution_keeps_the_tokens(tmp_path, scalar):
    """instantiate_core only writes out STEP_LIT(x): gcc -E of both gives the same tokens."""
    src = "".join(core_sources()[p] for p in CORE_PARTS + POSE_PARTS)
    (tmp_path / "a.c").write_text(src)
    (tmp_path / "b.c").write_text(instantiate_core(src, scalar))
    assert "STEP_LIT(1.0)" in src and "STEP_LIT(1.0)" not in (tmp_path / "b.c").read_text()
    lit = "x##f" if scalar == "float" else "x"
    defs = ["-DSTEP_N=3", "-DSTEP_POSE", f"-DSTEP_FLOAT={int(scalar == 'float')}", f"-DSTEP_LIT(x)={lit}"]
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


def test_friction_laws_compile_out(tmp_path):
    """<ARM>_STEP_NO_FRICTION_LAWS (the paper's embedded step): init refuses every law but
    model with the rule's code and the state is smaller than the library's (built with the
    laws, which accepts them: tests/test_runtime_cengine.py). Only the step is compiled; the
    model comes from the library."""
    from runtime_test_support import ensure_c_library
    lib = Path(ensure_c_library())
    for f in ("tachi_dd3.h", "tachi_dd3_step.h", "tachi_dd3_step.c"):
        (tmp_path / f).write_text((GEN / f).read_text())
    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include "tachi_dd3_step.h"\n'
        "int main(void)\n{\n    static tachi_dd3_step_state s;\n    tachi_dd3_step_config c;\n"
        "    double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};\n    int law;\n"
        "    for (law = 0; law < 6; ++law) {\n        tachi_dd3_step_config_default(&c);\n"
        "        c.friction_law = law;\n"
        '        printf("%d ", tachi_dd3_step_init(&s, &c, I, I, I));\n    }\n'
        '    printf("%lu\\n", (unsigned long)sizeof s);\n    return 0;\n}\n')
    r = _gcc([*STRICT, "-O0", "-DTACHI_DD3_STEP_NO_FRICTION_LAWS", "-o", "m", "main.c",
              "tachi_dd3_step.c", str(lib), f"-Wl,-rpath,{lib.parent}", "-lm"], tmp_path)
    assert r.returncode == 0, r.stderr
    out = subprocess.run(["./m"], cwd=tmp_path, capture_output=True, text=True,
                         check=True).stdout.split()
    assert out[:6] == ["0"] + [str(config_rules.CONFIG_CODES["friction"])] * 5
    import ctypes
    f = getattr(ctypes.CDLL(str(lib)), "tachi_dd3_step_state_size")
    f.restype = ctypes.c_size_t
    assert int(out[6]) < f()
