"""Property-based tests (hypothesis): every generated input to the arm-file parser, the URDF
importer and the swing-log loader either works or gives the documented error
(ArmFileError / LogError, one line per problem naming the file; the CLI's one line and
exit code 2), never another exception.

Derandomized (the same examples on every run) and without an example database, so the
suite stays deterministic and writes nothing into the tree.
"""
from __future__ import annotations

import contextlib
import copy
import io
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from sweeps import examples  # noqa: E402  (make test: a fifth; make test-all: all)

from derive.armfile import Arm, ArmFileError, parse_arm
from derive.armload import load_arm
from derive.armwrite import _val

ROOT = Path(__file__).resolve().parent.parent
GOOD_TEXT = (ROOT / "arms" / "tachi_dd3.toml").read_text()
GOOD = tomllib.loads(GOOD_TEXT)

SETTINGS = dict(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                       HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large])

# ---------------------------------------------------------------- values

EXTREME_FLOATS = [0.0, -0.0, 5e-324, -5e-324, 1e-300, 1e-12, 1e12, 1.0000001e12, 1e160, -1e160,
                  1.7e308, -1.7e308, math.inf, -math.inf, math.nan]
NASTY_TEXT = ['"""', "*/", "/*", "??/", "\\", "\x00", "\r", "\n", "\u2028", "\u202e", "\ufeff",
              "-->", "C:\\Users\\lab", "' or 1=1", "\U0001f600", "x" * 300]

scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(EXTREME_FLOATS),
    st.integers(),
    st.integers(min_value=-10 ** 400, max_value=10 ** 400),
    st.booleans(),
    st.text(max_size=20),
    st.sampled_from(NASTY_TEXT),
    st.datetimes(),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=8)


def paths(d, prefix=()):
    """Every (path, container) in a parsed TOML document."""
    out = [prefix]
    if isinstance(d, dict):
        for k, v in d.items():
            out += paths(v, prefix + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out += paths(v, prefix + (i,))
    return out


GOOD_PATHS = [p for p in paths(GOOD) if p]


@st.composite
def mutated_docs(draw):
    """The default arm file with 1-4 values replaced, deleted or extra keys added."""
    doc = copy.deepcopy(GOOD)
    for _ in range(draw(st.integers(1, 4))):
        p = draw(st.sampled_from(GOOD_PATHS))
        parent = doc
        try:
            for k in p[:-1]:
                parent = parent[k]
            action = draw(st.sampled_from(["number", "number", "number", "replace",
                                           "replace", "delete", "add"]))
            if action == "number" and isinstance(parent[p[-1]], (int, float)):
                parent[p[-1]] = draw(st.one_of(st.floats(-1e13, 1e13),
                                               st.sampled_from(EXTREME_FLOATS),
                                               st.integers(-10 ** 20, 10 ** 20)))
            elif action in ("replace", "number"):
                parent[p[-1]] = draw(values)
            elif action == "delete":
                del parent[p[-1]]
            elif isinstance(parent, dict):
                parent[draw(st.text(max_size=10))] = draw(values)
        except (KeyError, IndexError, TypeError):
            continue
    return doc


def check_problems(e: ArmFileError, source: str):
    assert e.problems
    for p in e.problems:
        assert "\n" not in p and "\r" not in p, p
        assert p.startswith(f"{source}: "), p


def toml_text(doc) -> str | None:
    """A TOML text for doc (None when doc has values TOML cannot hold)."""
    lines, tables = [], []
    try:
        for k, v in doc.items():           # plain keys (tables inline) before [[arrays]]
            if isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for item in v:
                    tables.append(f"[[{_val(k)}]]")
                    tables += [f"{_val(kk)} = {_val(vv)}" for kk, vv in item.items()]
            else:
                lines.append(f"{_val(k)} = {_val(v)}")
    except TypeError:
        return None
    return "\n".join(lines + tables) + "\n"


@settings(max_examples=examples(600), **SETTINGS)
@given(mutated_docs())
def test_parse_arm_never_raises_anything_else(doc):
    try:
        arm = parse_arm(doc, source="<prop>")
    except ArmFileError as e:
        check_problems(e, "<prop>")
        event("refused")
        return
    event("valid")
    assert isinstance(arm, Arm)
    for j in arm.joints:
        for x in (*j.origin_xyz, *j.axis, j.link.mass, *j.link.com, *j.link.inertia):
            assert math.isfinite(x)
    # a valid arm survives the resolved-arm-file round trip exactly
    from derive.armwrite import resolved_arm_text
    again = parse_arm(tomllib.loads(resolved_arm_text(arm)), source="<prop>")
    assert again.joints == arm.joints and again.description == arm.description


@settings(max_examples=examples(100), **SETTINGS)
@given(st.dictionaries(st.text(max_size=8), values, max_size=5))
def test_any_provenance_survives_the_resolved_arm_file(prov):
    """[provenance] is free-form: whatever TOML holds there, --write-arm (and the
    identification's writer) writes a file that loads again."""
    from derive.armwrite import resolved_arm_text
    doc = copy.deepcopy(GOOD)
    doc["provenance"] = prov
    arm = parse_arm(doc, source="<prop>")
    again = parse_arm(tomllib.loads(resolved_arm_text(arm)), source="<prop>")
    assert again.joints == arm.joints and set(again.raw.get("provenance", {})) == set(prov)


@settings(max_examples=examples(150), **SETTINGS)
@given(doc=mutated_docs(), bom=st.booleans())
def test_load_arm_file_never_raises_anything_else(tmp_path_factory, doc, bom):
    text = toml_text(doc)
    if text is None:
        return
    p = tmp_path_factory.mktemp("prop") / "arm.toml"
    p.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode("utf-8", "surrogatepass"))
    try:
        load_arm(p)
    except ArmFileError as e:
        check_problems(e, str(p))


@settings(max_examples=examples(150), **SETTINGS)
@given(st.one_of(st.binary(max_size=300),
                 st.text(max_size=300).map(lambda s: s.encode("utf-8", "surrogatepass")),
                 st.builds(lambda a, b, c: (GOOD_TEXT[:a] + b + GOOD_TEXT[c:]).encode(),
                           st.integers(0, len(GOOD_TEXT)), st.text(max_size=30),
                           st.integers(0, len(GOOD_TEXT)))))
def test_arbitrary_bytes_as_arm_file(tmp_path_factory, blob):
    p = tmp_path_factory.mktemp("prop") / "arm.toml"
    p.write_bytes(blob)
    try:
        load_arm(p)
    except ArmFileError as e:
        check_problems(e, str(p))


def _cli(*args):
    from derive.__main__ import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    return rc, err.getvalue()


def _numeric_paths():
    out = []
    for p in GOOD_PATHS:
        v = GOOD
        for k in p:
            v = v[k]
        if isinstance(v, float) and p[0] in ("joint", "end_effector", "arm"):
            out.append(p)
    return out


@settings(max_examples=6, **SETTINGS)
@given(st.lists(st.tuples(st.sampled_from(_numeric_paths()),
                          st.sampled_from([1e12, -1e12, 1e-300, 5e-324, 0.0, 3e11])),
                min_size=1, max_size=3))
def test_cli_with_extreme_values_in_range(tmp_path_factory, edits):
    """Through `python -m derive` (generation included): exit 0, or 2 with one line per
    problem naming the file; never a traceback."""
    doc = copy.deepcopy(GOOD)
    for p, v in edits:
        c = doc
        for k in p[:-1]:
            c = c[k]
        c[p[-1]] = v
    d = tmp_path_factory.mktemp("cli")
    p = d / "arm.toml"
    p.write_text(toml_text(doc))
    rc, err = _cli(p, "--out", d / "gen", "--quiet", "--formulation", "recursive")
    event(f"exit {rc}")
    assert rc in (0, 2), err
    lines = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    if rc == 2:
        assert lines and all(ln.startswith(f"error: {p}: ") for ln in lines), err


# ---------------------------------------------------------------- URDF

XML_TEXT = st.text(st.characters(blacklist_categories=("Cs", "Cc")), max_size=8)
names = st.one_of(st.sampled_from(["base", "l1", "l2", "l3", "tool", "a b", '"*/', "", "-->"]),
                  XML_TEXT)
numbers = st.one_of(st.sampled_from(["0", "1", "0.1", "-0.5", "1e308", "1e160", "nan", "inf",
                                     "x", "", "1 2", "1e-300", "9" * 400, "1_0", "1e12",
                                     "-1e13"]),
                    st.floats(allow_nan=True).map(repr))
triples = st.one_of(st.tuples(numbers, numbers, numbers).map(" ".join), numbers)
EXTREME_TEXT = ["1e308", "1.7e308", "1e160", "-1e160", "9" * 400, "1e-320", "1e13", "1e12"]


def _link(name, m="1.0", com="0.1 0 0", I=("0.01", "0.01", "0.01", "0", "0", "0")):
    return {"tag": "link", "name": name, "inertial": {"origin": {"xyz": com, "rpy": "0 0 0"},
            "mass": m, "inertia": dict(zip(("ixx", "iyy", "izz", "ixy", "ixz", "iyz"), I))}}


def _joint(name, parent, child, kind="revolute"):
    return {"tag": "joint", "name": name, "type": kind, "parent": parent, "child": child,
            "origin": {"xyz": "0 0 0.1", "rpy": "0 0 0"}, "axis": "0 1 0", "effort": "10",
            "damping": "0.1", "friction": "0.05"}


def _xml(robot_name, items):
    from xml.sax.saxutils import quoteattr as qa
    out = [f"<robot name={qa(robot_name)}>"]
    for it in items:
        if it["tag"] == "link":
            ine = it.get("inertial")
            body = ""
            if ine is not None:
                o = ine.get("origin")
                body = "<inertial>" + (f"<origin xyz={qa(o['xyz'])} rpy={qa(o['rpy'])}/>"
                                       if o else "")
                if ine.get("mass") is not None:
                    body += f"<mass value={qa(ine['mass'])}/>"
                if ine.get("inertia") is not None:
                    body += "<inertia " + " ".join(f"{k}={qa(v)}" for k, v in
                                                   ine["inertia"].items()) + "/>"
                body += "</inertial>"
            out.append(f"<link name={qa(it['name'])}>{body}</link>")
        else:
            s = f"<joint name={qa(it['name'])} type={qa(it['type'])}>"
            if it.get("parent") is not None:
                s += f"<parent link={qa(it['parent'])}/>"
            if it.get("child") is not None:
                s += f"<child link={qa(it['child'])}/>"
            if it.get("origin"):
                s += f"<origin xyz={qa(it['origin']['xyz'])} rpy={qa(it['origin']['rpy'])}/>"
            if it.get("axis") is not None:
                s += f"<axis xyz={qa(it['axis'])}/>"
            if it.get("effort") is not None:
                s += f"<limit effort={qa(it['effort'])}/>"
            if it.get("damping") is not None:
                s += f"<dynamics damping={qa(it['damping'])} friction={qa(it['friction'])}/>"
            if it.get("mimic"):
                s += "<mimic joint='x'/>"
            out.append(s + "</joint>")
    return "\n".join(out + ["</robot>"])


@st.composite
def urdfs(draw):
    """A valid chain base -> l1 .. ln (-> tool), then 0-4 random mutations."""
    n = draw(st.integers(1, 3))
    items = [{"tag": "link", "name": "base"}]
    prev = "base"
    for i in range(1, n + 1):
        items.append(_link(f"l{i}"))
        items.append(_joint(f"j{i}", prev, f"l{i}", draw(st.sampled_from(
            ["revolute", "continuous"]))))
        prev = f"l{i}"
    if draw(st.booleans()):
        items += [{"tag": "link", "name": "tool"}, dict(_joint("fix", prev, "tool", "fixed"))]
    for _ in range(draw(st.integers(0, 4))):
        it = draw(st.sampled_from(items))
        what = draw(st.sampled_from(["attr", "attr", "drop", "name", "type", "extra", "mimic",
                                     "no_inertial", "extreme", "extreme"]))
        if what == "extreme":          # one huge or tiny value in an otherwise valid file
            big = draw(st.sampled_from(EXTREME_TEXT))
            if it["tag"] == "joint":
                key = draw(st.sampled_from(["effort", "damping", "friction", "xyz", "rpy"]))
                if key in ("xyz", "rpy"):
                    it["origin"][key] = f"{big} 0 0"
                else:
                    it[key] = big
            elif it.get("inertial"):
                key = draw(st.sampled_from(["mass", "com", "ixx", "iyy", "izz"]))
                if key == "mass":
                    it["inertial"]["mass"] = big
                elif key == "com":
                    it["inertial"]["origin"]["xyz"] = f"{big} {big} 0"
                else:
                    for k in ("ixx", "iyy", "izz"):
                        it["inertial"]["inertia"][k] = big
        elif what == "attr":
            if it["tag"] == "joint":
                key = draw(st.sampled_from(["axis", "effort", "damping", "friction", "parent",
                                            "child"]))
                it[key] = draw(st.one_of(triples, names)) if key in ("parent", "child") \
                    else draw(triples)
                if draw(st.booleans()):
                    it["origin"] = {"xyz": draw(triples), "rpy": draw(triples)}
            elif it.get("inertial"):
                key = draw(st.sampled_from(["mass", "com", "ixx", "iyy", "ixy", "izz"]))
                if key == "mass":
                    it["inertial"]["mass"] = draw(numbers)
                elif key == "com":
                    it["inertial"]["origin"]["xyz"] = draw(triples)
                else:
                    it["inertial"]["inertia"][key] = draw(numbers)
        elif what == "drop":
            items.remove(it) if len(items) > 1 else None
        elif what == "name":
            it["name"] = draw(names)
        elif what == "type" and it["tag"] == "joint":
            it["type"] = draw(st.sampled_from(["prismatic", "floating", "planar", "fixed",
                                               "bogus", ""]))
        elif what == "extra":
            items.append(_link(draw(names), draw(numbers)))
        elif what == "mimic" and it["tag"] == "joint":
            it["mimic"] = True
        elif what == "no_inertial" and it["tag"] == "link":
            it.pop("inertial", None)
    tip = draw(st.one_of(st.just(prev), st.just("tool"), st.none(), names))
    return _xml(draw(st.one_of(st.just("robot"), names)), items), tip


@settings(max_examples=examples(600), **SETTINGS)
@given(urdfs(), st.booleans())
def test_urdf_import_never_raises_anything_else(tmp_path_factory, case, bom):
    text, tip = case
    p = tmp_path_factory.mktemp("urdf") / "r.urdf"
    p.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode("utf-8", "surrogatepass"))
    try:
        arm = load_arm(p, tip=tip)
    except ArmFileError as e:
        check_problems(e, str(p))
        event("refused: " + e.problems[0].split(": ", 2)[-1][:25])
        return
    event("valid")
    assert arm.n >= 1
    # --write-arm's resolved arm file loads to the identical model
    from derive.armwrite import resolved_arm_text
    again = parse_arm(tomllib.loads(resolved_arm_text(arm)), source="<resolved>")
    assert again.joints == arm.joints and again.ee_point == arm.ee_point
    assert again.description == arm.description


@settings(max_examples=examples(100), **SETTINGS)
@given(st.one_of(st.binary(max_size=200),
                 st.text(max_size=200).map(lambda s: ("<robot>" + s).encode("utf-8",
                                                                           "surrogatepass"))))
def test_arbitrary_bytes_as_urdf(tmp_path_factory, blob):
    p = tmp_path_factory.mktemp("urdf") / "r.urdf"
    p.write_bytes(blob)
    try:
        load_arm(p, tip="tool")
    except ArmFileError as e:
        check_problems(e, str(p))


# ---------------------------------------------------------------- swing logs

from derive.identification.logs import LogError, load_campaign, load_log  # noqa: E402
from derive.identification.pendulum import pendulum_arm  # noqa: E402

SCALE = {"method": "static_torque", "torque": 4.905, "angle": 0.0, "sigma": 0.02}
PEND = pendulum_arm()
cells = st.one_of(st.sampled_from(["0", "1", "-1", "0.5", "nan", "inf", "", "x", "1e308",
                                   "9" * 400, " 2 ", "1,2"]),
                  st.integers(-10 ** 6, 10 ** 6).map(str),
                  st.floats(allow_nan=True).map(repr))
meta_values = st.one_of(values, st.sampled_from(["j", "free", "spring", "coast_down", "counts",
                                                 "rad", 1, -1, 4096, 0, {}]),
                        st.fixed_dictionaries({"method": st.sampled_from(
                            ["none", "static_torque", "added_mass", "virtual_spring", "x"])},
                            optional={"torque": values, "angle": values, "mass": values,
                                      "position": values, "stiffness": values,
                                      "base": values, "reference": values,
                                      "sigma": values}))
META_KEYS = ["joint", "kind", "locked", "units", "counts_per_rev", "zero_counts", "direction",
             "sample_rate", "skip", "scale", "name", "notes", "bogus"]


@st.composite
def logs(draw):
    """A valid counts log of a damped swing (CSV text, manifest metadata), then 0-4 random
    mutations of its cells, columns, header lines and metadata."""
    n = draw(st.integers(50, 1000))
    tt = np.arange(n) / 200.0
    counts = np.round(1024 + 300 * np.exp(-0.3 * tt) * np.cos(6.28 * tt)).astype(int)
    counts[:20] = counts[20]
    cols = ["t", "counts"]
    rows = [[f"{x:g}", str(c)] for x, c in zip(tt, counts)]
    header = []
    meta = {"joint": "j", "kind": "free", "locked": {}, "units": "counts",
            "counts_per_rev": 4096, "zero_counts": 0, "scale": dict(SCALE)}
    end_newline = True
    for _ in range(draw(st.integers(0, 4))):
        what = draw(st.sampled_from(["cell", "cell", "row", "col", "header", "meta", "meta",
                                     "drop_meta", "newline", "extreme", "extreme"]))
        if what == "extreme":
            meta[draw(st.sampled_from(["counts_per_rev", "zero_counts", "skip", "sample_rate",
                                       "direction"]))] = draw(st.sampled_from(
                [10 ** 400, -10 ** 400, 2 ** 53 + 1, 1e308, -1e308, 1e-320, 0, 2, 10 ** 30]))
        elif what == "cell":
            row = rows[draw(st.integers(0, n - 1))]
            row[draw(st.integers(0, len(row) - 1))] = draw(cells)
        elif what == "row":
            i = draw(st.integers(0, n - 1))
            rows[i] = rows[i] + [draw(cells)] if draw(st.booleans()) else rows[i][:1]
        elif what == "col":
            cols[draw(st.integers(0, 1))] = draw(st.sampled_from(["time", "q", "x", "", "t_s",
                                                                  "counts ", "\ufefft"]))
        elif what == "header":
            k, v = draw(st.sampled_from(META_KEYS)), draw(meta_values)
            if _toml_ok(v):
                header.append(f"# {k} = {_val(v)}")
            else:
                header.append("# " + draw(XML_TEXT))
        elif what == "meta":
            meta[draw(st.sampled_from(META_KEYS))] = draw(meta_values)
        elif what == "drop_meta":
            meta.pop(draw(st.sampled_from(sorted(meta))), None)
        else:
            end_newline = False
    text = "\n".join(header + [",".join(cols)] + [",".join(r) for r in rows])
    return text + ("\n" if end_newline else ""), meta, draw(st.booleans())


def _toml_ok(v):
    try:
        tomllib.loads("x = " + _val(v))
        return True
    except Exception:
        return False


@settings(max_examples=examples(300), **SETTINGS)
@given(logs())
def test_log_loader_never_raises_anything_else(tmp_path_factory, case):
    text, meta, bom = case
    d = tmp_path_factory.mktemp("log")
    p = d / "s.csv"
    p.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode("utf-8", "surrogatepass"))
    problems = []
    lg = load_log(PEND, p, meta, problems=problems)
    event("loaded" if lg is not None else "refused")
    if lg is None:
        assert problems and all(isinstance(x, str) and "\n" not in x for x in problems), problems
    else:
        assert np.all(np.isfinite(lg.q)) and np.all(np.diff(lg.t) > 0)


@settings(max_examples=examples(100), **SETTINGS)
@given(logs(), st.dictionaries(st.sampled_from(["campaign", "log", "extra"]), values,
                               max_size=2))
def test_campaign_loader_never_raises_anything_else(tmp_path_factory, case, extra):
    text, meta, bom = case
    d = tmp_path_factory.mktemp("camp")
    (d / "s.csv").write_bytes(text.encode("utf-8", "surrogatepass"))
    entry = dict(meta, file="s.csv")
    man_text = (toml_text(extra) or "") if "log" in extra else (
        "[[log]]\n" + "\n".join(f"{_val(k)} = {_val(v)}" for k, v in entry.items()
                                if _toml_ok(v)) + "\n")
    m = d / "campaign.toml"
    m.write_bytes((b"\xef\xbb\xbf" if bom else b"") + man_text.encode("utf-8", "surrogatepass"))
    try:
        load_campaign(m, PEND)
    except LogError as e:
        assert e.problems and all("\n" not in x for x in e.problems), e.problems


@settings(max_examples=12, **SETTINGS)
@given(logs())
def test_fit_of_any_loaded_log_never_raises_anything_else(tmp_path_factory, case):
    """What the loader accepts, the fit takes or refuses with a LogError."""
    from derive.identification.fit import fit_swing
    text, meta, bom = case
    p = tmp_path_factory.mktemp("fit") / "s.csv"
    p.write_bytes(text.encode("utf-8", "surrogatepass"))
    lg = load_log(PEND, p, meta, problems=[])
    if lg is None:
        return
    try:
        f = fit_swing(lg, n_boot=0)
    except LogError as e:
        assert e.problems and all("\n" not in x for x in e.problems)
        event("fit refused")
        return
    event("fitted")
    assert math.isfinite(f.rms) and f.expected_rms > 0
