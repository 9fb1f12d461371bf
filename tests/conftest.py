"""Make the repository and YADE's Python package importable in the test process."""
import os
import sys
from pathlib import Path

# one thread per YADE process: parallel force summation would break same-seed-same-result
os.environ["OMP_NUM_THREADS"] = "1"

ROOT = Path(__file__).resolve().parents[1]
YADE_PY = "/usr/lib/x86_64-linux-gnu/yade-double/py"
for p in (str(ROOT), YADE_PY):
    if p not in sys.path:
        sys.path.insert(0, p)
