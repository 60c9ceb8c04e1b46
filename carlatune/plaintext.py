"""Docstrings as plain text, for the command line's own listings (``profiles derivations``).

Python docstrings here are reStructuredText: ``literal``, `interpreted`, and roles such as
:func:`~carlatune.derived.derivation` or :mod:`text <target>`. A terminal shows the text.
"""

from __future__ import annotations

import re

# :role:`text <target>`, :role:`~a.b.c`, :role:`a.b.c`
_ROLE = re.compile(r":[a-z]+(?::[a-z]+)?:`([^`]+)`")
_LITERAL = re.compile(r"``(.+?)``")
_INTERPRETED = re.compile(r"`([^`]+)`")
_TITLED = re.compile(r"^(.*?)\s*<[^<>]+>$", re.S)


def _role(match: re.Match[str]) -> str:
    text = match.group(1)
    titled = _TITLED.match(text)
    if titled is not None and titled.group(1):
        return titled.group(1)
    if text.startswith("~"):
        return text[1:].rsplit(".", 1)[-1]
    return text


def plain(text: str) -> str:
    """``text`` without reStructuredText inline markup, whitespace runs as one space."""
    text = _ROLE.sub(_role, text)
    text = _LITERAL.sub(r"\1", text)
    text = _INTERPRETED.sub(r"\1", text)
    return " ".join(text.split())


def summary(doc: str | None) -> str:
    """The first paragraph of a docstring, as plain text on one line."""
    return plain((doc or "").strip().split("\n\n")[0])
