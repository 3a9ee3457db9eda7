"""The one definition of the C compiler flags the generated C must pass.

The generator's compile check, the tests, the benchmark and `make embedded` all read
these lists (the Makefile through `python -m derive.backends.cflags NAME`), so the
warning set is stated once:

* C_FLAGS: C99, -Wall -Wextra -pedantic, warnings are errors (every generated file);
* C_FLOAT_FLAGS: added for a --c-scalar float build: no implicit float -> double
  promotion anywhere (-Wdouble-promotion);
* CORTEX_M4F_FLAGS: the Cortex-M4F target of `make embedded` (single-precision FPU,
  hard-float ABI, -O2; -fno-math-errno: the generated code never reads errno, so sqrtf and
  fabsf become single FPU instructions instead of libm calls with errno wrappers).
"""
from __future__ import annotations

import sys

C_STD = ["-std=c99"]
C_WARNINGS = ["-Wall", "-Wextra", "-pedantic", "-Werror"]
C_FLAGS = C_STD + C_WARNINGS
C_FLOAT_FLAGS = ["-Wdouble-promotion"]
CORTEX_M4F_FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16",
                    "-O2", "-fno-math-errno"]

SETS = {"c": C_FLAGS, "float": C_FLAGS + C_FLOAT_FLAGS, "warnings": C_WARNINGS,
        "cortex-m4f": CORTEX_M4F_FLAGS}


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or args[0] not in SETS:
        print(f"usage: python -m derive.backends.cflags {{{'|'.join(SETS)}}}", file=sys.stderr)
        return 2
    print(" ".join(SETS[args[0]]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
