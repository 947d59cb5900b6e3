"""Makes the scripts in this folder run this checkout's drumsim, not an installed copy.

Each script imports it before drumsim: a ``pip install .`` made earlier is a snapshot, and a study
run on it measures old code without a word (this happened: a cross-validation report regenerated
after a change showed the installed version's numbers).
"""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
