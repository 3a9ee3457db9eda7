"""Every tagged code block of README.md and docs/*.md runs as written.

- ```python: executed as a program (cwd: a scratch folder holding copies of generated/,
  arms/ and tests/data/ and a generated Panda, PYTHONPATH: the checkout);
- ```c: compiled as a complete program with the generated C (-std=c99 -Wall -Wextra
  -pedantic -Werror) and run;
- ```sh: `bash -n`; every `make TARGET` must be a Makefile target and every
  `python -m MODULE` an importable module (the commands themselves are the suite's own:
  `make derive`/`make test` are what CI runs);
- ```toml: parsed with tomllib.
Untagged blocks are program output, file excerpts or diagrams and are not run. Any other
tag is an error, so a new block cannot silently escape the check.
"""
from __future__ import annotations

import importlib.util
import os
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from derive.backends.cflags import C_FLAGS  # the one definition of the warning flags
from runtime_test_support import require_gcc

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LANGS = {"python", "c", "sh", "toml"}
FENCE = re.compile(r"^```([A-Za-z0-9_+-]*)[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)


def blocks():
    out = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        for m in FENCE.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            out.append(pytest.param(doc, line, m.group(1), m.group(2),
                                    id=f"{doc.relative_to(ROOT)}:{line}"))
    return out


BLOCKS = blocks()


def test_blocks_found_and_tagged():
    assert len(BLOCKS) >= 10
    tags = {p.values[2] for p in BLOCKS}
    assert tags - {""} <= LANGS, f"unknown code-block languages: {sorted(tags - LANGS)}"
    assert {"python", "c", "sh"} <= tags


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("docs")
    shutil.copytree(ROOT / "generated", d / "generated",
                    ignore=shutil.ignore_patterns(".*"))
    shutil.copytree(ROOT / "arms", d / "arms")
    shutil.copytree(ROOT / "tests" / "data", d / "tests" / "data")
    import gencache          # the Panda test_redundant_arm.py derives too: once per run
    gencache.generate(ROOT / "tests" / "data" / "panda_arm.toml", d / "generated")
    return d


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["MPLBACKEND"] = "Agg"
    return env


def _make_targets():
    text = (ROOT / "Makefile").read_text()
    return set(re.findall(r"^([A-Za-z][\w-]*)\s*:(?!=)", text, re.M))


@pytest.mark.parametrize("doc, line, lang, code", [p for p in BLOCKS if p.values[2]])
def test_block_runs(doc, line, lang, code, workdir, tmp_path):
    where = f"{doc.relative_to(ROOT)}:{line}"
    if lang == "python":
        script = tmp_path / "snippet.py"
        script.write_text(code)
        r = subprocess.run([sys.executable, str(script)], cwd=workdir, env=_env(),
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, f"{where}: the Python block fails:\n{r.stderr[-3000:]}"
    elif lang == "c":
        cc = require_gcc()
        src = tmp_path / "snippet.c"
        src.write_text(code)
        gen = sorted({m for m in re.findall(r'#include "(\w+)\.h"', code)})
        objs = [str(workdir / "generated" / (g.removesuffix("_step") if g.endswith("_step")
                                            else g) / f"{g}.c") for g in gen]
        incs = sorted({f"-I{Path(o).parent}" for o in objs})
        exe = tmp_path / "snippet"
        r = subprocess.run([cc, *C_FLAGS, "-O1",
                            *incs, str(src), *objs, "-lm", "-o", str(exe)],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, f"{where}: the C block does not compile:\n{r.stderr[-3000:]}"
        r = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, f"{where}: the C program fails: {r.stdout}{r.stderr}"
    elif lang == "sh":
        r = subprocess.run(["bash", "-n"], input=code, capture_output=True, text=True)
        assert r.returncode == 0, f"{where}: not valid shell: {r.stderr}"
        targets = _make_targets()
        joined = code.replace("\\\n", " ")
        for cmd in joined.splitlines():
            cmd = cmd.split("#", 1)[0].strip()
            if not cmd:
                continue
            words = shlex.split(cmd)
            if words[0] == "make":
                named = [w for w in words[1:] if "=" not in w and not w.startswith("-")]
                for t in named or ["all"]:
                    assert t in targets, f"{where}: `{cmd}`: no Makefile target {t!r}"
            for i, w in enumerate(words[:-2]):
                if re.search(r"python3?$", w) and words[i + 1] == "-m":
                    mod = words[i + 2]
                    assert importlib.util.find_spec(mod) is not None, \
                        f"{where}: `{cmd}`: no module {mod!r}"
    elif lang == "toml":
        try:
            tomllib.loads(code)
        except tomllib.TOMLDecodeError as e:
            pytest.fail(f"{where}: invalid TOML: {e}")
