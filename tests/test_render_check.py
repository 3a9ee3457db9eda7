"""derive.render.check_files: the compile check that runs before anything is written
(every translation unit compiled with the strict flags, in parallel; the first failure in
file-name order is reported with the compiler's words)."""
import shutil

import pytest

from derive.render import check_files

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None,
                                reason="no C compiler on this machine")

GOOD = "double m_f(double x) { return 2.0 * x; }\n"


def test_clean_sources_pass():
    files = {"m.py": "X = 1\n", "m.c": GOOD, "m_step.c": "int m_g(int a) { return a + 1; }\n"}
    assert check_files(files, "m", {}) is True


@pytest.mark.parametrize("bad", ["m.c", "m_step.c"])
def test_a_warning_in_any_unit_fails_naming_it(bad):
    files = {"m.py": "X = 1\n", "m.c": GOOD, "m_step.c": GOOD.replace("m_f", "m_g")}
    files[bad] = "int m_h(void) { int unused; return 0; }\n"     # -Wall -Werror
    with pytest.raises(RuntimeError, match=rf"generated {bad} does not compile cleanly"):
        check_files(files, "m", {})


def test_both_failing_reports_the_first_by_name():
    files = {"m.py": "X = 1\n", "m.c": "int m_a(void) { return y; }\n",
             "m_step.c": "int m_b(void) { return z; }\n"}
    with pytest.raises(RuntimeError, match=r"generated m\.c does not compile") as e:
        check_files(files, "m", {})
    assert "m_a" in str(e.value) and "m_b" not in str(e.value)


def test_python_syntax_error_fails_before_any_c():
    with pytest.raises(SyntaxError):
        check_files({"m.py": "def (:\n", "m.c": GOOD}, "m", {})
