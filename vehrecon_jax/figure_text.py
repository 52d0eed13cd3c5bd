"""Text printed on figures carries no machine path: a command line in a footer keeps the names of
its folders and files but not where they were on the machine that ran it."""

from __future__ import annotations

import re

_ABSOLUTE = re.compile(r"(?<![\w.])(?:/[^\s/'\"=,]+)+/?")


def without_machine_paths(text: str) -> str:
    """``text`` with every absolute path shortened to its last component, marked ``.../``
    (``--root /tmp/b/bench`` -> ``--root .../bench``)."""

    def shorten(match: re.Match) -> str:
        parts = [p for p in match.group(0).split("/") if p]
        return ".../" + parts[-1] if parts else match.group(0)

    return _ABSOLUTE.sub(shorten, text)
