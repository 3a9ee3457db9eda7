import os
import sys

# the fits and designs use small matrices: OpenBLAS threads only contend (set before numpy)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .cli import main  # noqa: E402

sys.exit(main())
