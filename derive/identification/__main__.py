import os
import sys

# the fits and designs use small matrices: OpenBLAS threads only contend (set before numpy)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

try:
    from .cli import main  # noqa: E402
except ModuleNotFoundError as e:          # numpy & co. missing: one line, not a traceback
    from .. import missing_dependency
    sys.exit(missing_dependency(e, "derive.identification"))

sys.exit(main())
