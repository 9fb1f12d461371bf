"""Make the repository and YADE's Python package importable in the test process."""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
YADE_PY = "/usr/lib/x86_64-linux-gnu/yade-double/py"
for p in (str(ROOT), YADE_PY):
    if p not in sys.path:
        sys.path.insert(0, p)
