"""The test-run cache of generations and C builds (tests/gencache.py) gives every caller
exactly what an uncached call would, in its own folder: the same bytes (the arm_file a
copy records included), its own copy that nothing else writes, a new derivation when any
input byte or option changes, a compile once per (bytes, flags), never a cached failure.

One test compares a hit with a real uncached generation of a 2-joint arm (two derivations,
about a second); the others count derivations with a stand-in for derive.generate's
generate (the key is computed from the real arm file all the same)."""
from __future__ import annotations

import filecmp
import shutil
from pathlib import Path

import pytest

import gencache
from derive import generate as G
from derive.generate import Result, generate

ROOT = Path(__file__).resolve().parent.parent


def _arm2(path: Path, name="cache2") -> Path:
    base = (ROOT / "arms" / "tachi_dd3.toml").read_text()
    i = base.index('[[joint]]\nname = "elbow"')
    j = base.index("[end_effector]")
    text = (base[:i] + base[j:]).replace('point = [0.35, 0.0, 0.0]', 'point = [0.4, 0.0, 0.0]')
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text.replace('name = "tachi_dd3"', f'name = "{name}"'))
    return path


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh cache of this test's own (the run's cache stays untouched)."""
    monkeypatch.setattr(gencache, "ROOT", tmp_path / "cache")
    monkeypatch.setattr(gencache, "STATS", dict.fromkeys(gencache.STATS, 0))
    return gencache


@pytest.fixture
def fake(monkeypatch):
    """derive.generate.generate replaced by a stand-in that writes one file naming its
    call; returns the list of calls."""
    calls = []

    def stand_in(arm_path, out_root, force=False, write=True, **kw):
        calls.append((Path(arm_path).read_text(), kw))
        module = "cache2_sym" if kw.get("symbolic") else "cache2"
        d = Path(out_root) / module
        d.mkdir(parents=True, exist_ok=True)
        (d / "call.txt").write_text(f"{len(calls)} {sorted(kw.items())}")
        return Result(module, d, False, files={"call.txt": "..."})
    monkeypatch.setattr(G, "generate", stand_in)
    return calls


def _tree(d: Path) -> dict:
    return {p.relative_to(d).as_posix(): p.read_bytes() for p in sorted(d.rglob("*"))
            if p.is_file()}


def test_a_hit_is_the_bytes_an_uncached_generation_writes(cache, tmp_path):
    # the arm lies outside the checkout: its files record it relative to their own folder
    a = cache.generate(_arm2(tmp_path / "a" / "arm.toml"), tmp_path / "a" / "gen", force=True)
    b = cache.generate(_arm2(tmp_path / "b" / "arm.toml"), tmp_path / "b" / "gen", force=True)
    assert cache.STATS["generate"] == 1 and cache.STATS["generate_hit"] == 1
    ref = generate(_arm2(tmp_path / "c" / "arm.toml"), out_root=tmp_path / "c" / "gen",
                   force=True)
    assert b.out_dir == tmp_path / "b" / "gen" / "cache2" and not b.skipped
    assert b.files == ref.files and b.ops == ref.ops and b.notes == ref.notes
    assert _tree(a.out_dir) == _tree(b.out_dir) == _tree(ref.out_dir)   # .fingerprint too
    assert '"arm_file": "../../arm.toml"' in (b.out_dir / "manifest.json").read_text()


def test_every_caller_gets_its_own_copy(cache, fake, tmp_path):
    p = _arm2(tmp_path / "arm.toml")
    a = cache.generate(p, tmp_path / "g1", force=True)
    (a.out_dir / "call.txt").write_text("edited")
    (a.out_dir / "new.txt").write_text("new")
    b = cache.generate(p, tmp_path / "g2", force=True)
    assert len(fake) == 1 and b.out_dir == tmp_path / "g2" / "cache2"
    assert _tree(b.out_dir) == {"call.txt": b"1 []"}


def test_any_changed_input_or_option_derives_again(cache, fake, tmp_path):
    p = _arm2(tmp_path / "arm.toml")
    defaults = {"symbolic": False, "c_route": "printer", "formulation": "auto"}
    for i, kw in enumerate([{}, defaults, {"symbolic": True}, {"formulation": "recursive"},
                            {"c_scalar": "float"}, {"c_route": "casadi"}, {"symbolic": True}]):
        cache.generate(p, tmp_path / f"g{i}", force=True, **kw)
    assert len(fake) == 5 and cache.STATS["generate_hit"] == 2
    p.write_text(p.read_text() + "\n# edited\n")                           # the bytes
    cache.generate(p, tmp_path / "h", force=True)
    assert len(fake) == 6 and fake[-1][0].endswith("# edited\n")
    # another place for the arm file relative to the output: the files record another path
    cache.generate(_arm2(tmp_path / "x" / "y" / "arm.toml"), tmp_path / "h2", force=True)
    assert len(fake) == 7
    # a folder that exists already goes through generate() itself (its skip/overwrite
    # rules), and so does write=False
    cache.generate(p, tmp_path / "h", force=True)
    cache.generate(p, tmp_path / "h3", write=False)
    assert len(fake) == 9 and cache.STATS["generate"] == 7


def test_a_failed_generation_is_not_cached_and_raises_as_generate_does(cache, tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[arm]\nname = 'bad'\n")
    with pytest.raises(Exception) as direct:
        generate(p, out_root=tmp_path / "g0", force=True)
    with pytest.raises(type(direct.value)) as cached:
        cache.generate(p, tmp_path / "g1", force=True)
    assert str(cached.value) == str(direct.value)
    assert not list((tmp_path / "cache").glob("gen/*"))


def test_a_compile_runs_once_per_bytes_and_flags_and_a_failure_is_not_kept(cache, tmp_path):
    gcc = shutil.which("gcc")
    assert gcc, "gcc is a prerequisite"
    src = tmp_path / "f.c"

    def build(out, *flags):
        return cache.compile_so([gcc, "-shared", "-fPIC", *flags, "-o", str(out), str(src)],
                                [src], out)
    src.write_text("double f(double x) { return 2.0 * x; }\n")
    assert build(tmp_path / "a" / "lib.so").returncode == 0
    assert build(tmp_path / "b" / "lib.so").returncode == 0
    assert filecmp.cmp(tmp_path / "a" / "lib.so", tmp_path / "b" / "lib.so", shallow=False)
    assert (tmp_path / "a" / "lib.so").stat().st_ino != (tmp_path / "b" / "lib.so").stat().st_ino
    assert (cache.STATS["compile"], cache.STATS["compile_hit"]) == (1, 1)
    assert build(tmp_path / "c" / "lib.so", "-O1").returncode == 0          # other flags
    src.write_text("double f(double x) { return 3.0 * x; }\n")              # other bytes
    assert build(tmp_path / "d" / "lib.so").returncode == 0
    assert not filecmp.cmp(tmp_path / "a" / "lib.so", tmp_path / "d" / "lib.so", shallow=False)
    assert (cache.STATS["compile"], cache.STATS["compile_hit"]) == (3, 1)
    src.write_text("double f(double x) { return y; }\n")
    assert build(tmp_path / "e" / "lib.so").returncode != 0
    assert build(tmp_path / "f" / "lib.so").returncode != 0                  # not cached
    assert (cache.STATS["compile"], cache.STATS["compile_hit"]) == (3, 1)
