"""The two C routes (our SX printer, CasADi's C code generator) give the same functions."""
import ctypes
import random
import re
import shutil
import subprocess

import pytest

import gencache
from derive.generate import ROOT
from derive.backends.cflags import C_FLAGS  # the one definition of the warning flags

if shutil.which("gcc") is None:      # a prerequisite (README): fail, never skip
    raise RuntimeError("tests/test_c_routes.py needs gcc on PATH")
FLAGS = [*C_FLAGS, "-O2", "-shared", "-fPIC"]


def _lib(out_dir, module):
    so = out_dir / f"lib{module}.so"
    subprocess.run(["gcc", *FLAGS, str(out_dir / f"{module}.c"), "-o", str(so), "-lm"],
                   check=True)
    return ctypes.CDLL(str(so))


@pytest.fixture(scope="module")
def routes(tmp_path_factory):
    out = {}
    for route in ("printer", "casadi"):
        d = tmp_path_factory.mktemp(route)
        res = gencache.generate(ROOT / "arms" / "offset_dd3.toml", out_root=d, force=True,
                                c_route=route)        # printer: conftest's offset_dd3
        out[route] = (_lib(res.out_dir, "offset_dd3"), res.out_dir)
    return out


def _signatures(header_text):
    """name -> list of (port, size, is_output) parsed from the generated header."""
    sigs = {}
    for m in re.finditer(r"^(?:void|int) offset_dd3_(\w+)\((.*)\);$", header_text, re.M):
        ports = []
        for part in m.group(2).split(","):
            pm = re.search(r"(const )?(?:double|[A-Z0-9_]+_REAL) (\w+)\[(?:[A-Z0-9_]+_AT_LEAST\()?(\d+)\)?\]", part)
            ports.append((pm.group(2), int(pm.group(3)), pm.group(1) is None))
        sigs[m.group(1)] = ports
    return sigs


def test_every_function_agrees(routes):
    (plib, pdir), (clib, cdir) = routes["printer"], routes["casadi"]
    header = (pdir / "offset_dd3.h").read_text()
    assert header == (cdir / "offset_dd3.h").read_text()
    assert "casadi" in (cdir / "offset_dd3.c").read_text().lower()
    sigs = _signatures(header)
    assert len(sigs) == 23       # 22 model and task-space functions + the regressor
    rng = random.Random(5)
    D = ctypes.c_double
    for name, ports in sigs.items():
        for _ in range(200):
            args_p, args_c, outs = [], [], []
            for pname, size, is_out in ports:
                if is_out:
                    a, b = (D * size)(), (D * size)()
                    outs.append((a, b))
                else:
                    vals = [rng.uniform(-1.5, 1.5) for _ in range(size)]
                    a = b = (D * size)(*vals)
                args_p.append(a)
                args_c.append(b)
            getattr(plib, f"offset_dd3_{name}")(*args_p)
            getattr(clib, f"offset_dd3_{name}")(*args_c)
            for a, b in outs:
                for x, y in zip(a, b):
                    assert abs(x - y) <= 1e-9 * (1 + abs(x)), (name, x, y)
