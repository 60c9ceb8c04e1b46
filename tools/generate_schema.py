"""``python tools/generate_schema.py``: regenerate profiles/schema.json and the key reference
of docs/profiles.md from the definitions in :mod:`carlatune.profile.schema`.

A development tool, run from a checkout: not installed with the package (tests/test_profile.py
checks that the shipped files are its output)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from carlatune.metrics import markdown_table
from carlatune.profile.schema import json_schema, markdown_reference

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- reference:begin -->", "<!-- reference:end -->"


def main() -> None:
    (ROOT / "profiles" / "schema.json").write_text(json.dumps(json_schema(), indent=1) + "\n")
    doc_path = ROOT / "docs" / "profiles.md"
    doc = doc_path.read_text()
    generated = (f"{BEGIN}\n### Keys\n\n{markdown_reference()}\n### Metrics\n\n"
                 f"{markdown_table()}{END}")
    doc = re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda _: generated, doc,
                 flags=re.S)
    doc_path.write_text(doc)


if __name__ == "__main__":
    main()
