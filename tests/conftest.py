"""Shared test setup. Keep small: helpers live in tests/validate.py and tests/reference.py."""

from __future__ import annotations

import sys
from pathlib import Path

TESTS_DIR = Path(__file__).resolve().parent
if str(TESTS_DIR) not in sys.path:  # `from validate import ...` works in every import mode
    sys.path.insert(0, str(TESTS_DIR))
