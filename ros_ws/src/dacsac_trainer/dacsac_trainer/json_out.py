"""How the benchmark commands hand out their result: one indented JSON object, printed and written."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def emit_json(result: Any, path: Path | None) -> None:
    """Print ``result`` as indented JSON and, when ``path`` is given, write it there (parents made)."""
    text = json.dumps(result, indent=2)
    print(text)
    if path:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text + "\n")
