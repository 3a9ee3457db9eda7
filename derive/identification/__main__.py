import sys

try:
    from .cli import main
except ModuleNotFoundError as e:          # numpy & co. missing: one line, not a traceback
    from .. import missing_dependency
    sys.exit(missing_dependency(e, "derive.identification"))

sys.exit(main())
