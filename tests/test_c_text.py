"""The compact text of the double-build C (derive/backends/c.py): repeated literals become
file-local constants, runs of zero outputs become loops; float builds keep their text."""

from derive.backends.base import Body
from derive.backends.c import name_constants, output_lines


def _ctx(statements, outputs, checks=()):
    return {"body": Body(unpack=[], statements=list(statements), outputs=outputs,
                         prelude=[], checks=list(checks))}


def _pair():
    f = _ctx([("t0", "0.088*sq_1"), ("t1", "FMA(-4.8965888601467475e-12,t0,0.088)")],
             [["t1+4.8965888601467475e-12", "0.5*t12", "t0*0.5"]], ["t1-1.25"])
    g = _ctx([("t0", "qd_0*0.088")], [["-0.088"]])
    return f, g


def test_repeated_long_literals_become_constants_numbered_by_first_use():
    f, g = _pair()
    assert name_constants([f, g]) == [("k1", "4.8965888601467475e-12")]  # 0.088: too short
    assert f["body"].statements[1] == ("t1", "FMA(-k1,t0,0.088)")
    assert f["body"].outputs[0] == ["t1+k1", "0.5*t12", "t0*0.5"]   # t12 is no literal
    f, g = _pair()
    assert name_constants([f, g], min_len=5) == [("k1", "0.088"),
                                                 ("k2", "4.8965888601467475e-12")]
    assert f["body"].statements[0] == ("t0", "k1*sq_1") and g["body"].outputs == [["-k1"]]


def test_a_literal_used_once_stays_in_place():
    f = _ctx([("t0", "0.123456789*sq_0")], [["t0"]])
    assert name_constants([f]) == [] and f["body"].statements[0][1] == "0.123456789*sq_0"


def test_runs_of_four_zeros_or_more_are_one_loop_and_shorter_runs_stay():
    ex = ["0.0"] * 4 + ["t1", "0.0", "0.0", "0.0", "t2"] + ["0.0"] * 5
    assert output_lines("J", ex, "0.0", True) == [
        "for (int i = 0; i < 4; ++i) J_out[i] = 0.0;", "J_out[4] = t1;", "J_out[5] = 0.0;",
        "J_out[6] = 0.0;", "J_out[7] = 0.0;", "J_out[8] = t2;",
        "for (int i = 9; i < 14; ++i) J_out[i] = 0.0;"]
    assert output_lines("J", ex, "0.0", False) == [f"J_out[{i}] = {e};" for i, e in enumerate(ex)]


def test_the_file_local_names_end_with_the_default_arms_c(tmp_path):
    """FMA, FMS and the constants k1, k2, ... are #undef at the end of the .c, so another
    arm's .c can follow it in one translation unit (every other name carries the prefix)."""
    import re
    import subprocess
    from pathlib import Path
    gen = Path(__file__).resolve().parent.parent / "generated" / "tachi_dd3"
    text = (gen / "tachi_dd3.c").read_text()
    local = sorted({m for m in re.findall(r"^#define (\w+)", text, re.M)
                    if not m.startswith("TACHI_DD3_")})
    assert "FMA" in local and "k1" in local, local
    unit = tmp_path / "unit.c"
    unit.write_text('#include "tachi_dd3.c"\n' + "".join(
        f"#ifdef {m}\n#error {m} is still defined\n#endif\n" for m in local))
    r = subprocess.run(["gcc", "-std=c99", "-fsyntax-only", f"-I{gen}", str(unit)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
