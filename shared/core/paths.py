"""Where the checkout is: the built-in hands and compose.yaml are read from it (an editable install)."""

from pathlib import Path

# shared/core/paths.py -> the repository's root folder
PROJECT_ROOT = Path(__file__).resolve().parents[2]
