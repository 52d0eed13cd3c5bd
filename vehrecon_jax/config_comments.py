"""The documentation of every config field, read from the comments of ``config.py`` itself, and
the commented TOML that ``vehrecon config`` prints.

A field's comment is the block of ``#`` lines right above it plus the comment at the end of its
line, in the source of :mod:`vehrecon_jax.config` (so that the documentation is written once,
beside the default it documents). ``tests/test_config_comments.py`` checks that every field has
one.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import io
import tokenize
from pathlib import Path

from vehrecon_jax import config as config_module


@functools.cache
def _class_field_comments() -> dict[str, dict[str, str]]:
    """``{class name: {field name: comment}}`` for the dataclasses of ``config.py``."""
    source = Path(config_module.__file__).read_text(encoding="utf-8")
    comments: dict[int, str] = {}
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            comments[token.start[0]] = token.string.lstrip("#").strip()
    lines = source.splitlines()
    result: dict[str, dict[str, str]] = {}
    for node in ast.parse(source).body:
        if not isinstance(node, ast.ClassDef):
            continue
        fields: dict[str, str] = {}
        for statement in node.body:
            if not (
                isinstance(statement, ast.AnnAssign) and isinstance(statement.target, ast.Name)
            ):
                continue
            above = []
            line = statement.lineno - 1  # 1-based line above the field
            while line >= 1 and lines[line - 1].strip().startswith("#"):
                above.insert(0, comments.get(line, ""))
                line -= 1
            trailing = [
                comments[n]
                for n in range(statement.lineno, statement.end_lineno + 1)
                if n in comments
            ]
            fields[statement.target.id] = " ".join(part for part in above + trailing if part)
        result[node.name] = fields
    return result


def field_comments(cls) -> dict[str, str]:
    """``{field: comment}`` of a config dataclass (empty string where none is written)."""
    documented = _class_field_comments().get(cls.__name__, {})
    return {f.name: documented.get(f.name, "") for f in dataclasses.fields(cls)}


#: Unit of a field, from its name's suffix (the config's naming rule).
UNIT_SUFFIXES = {"_m": "m", "_deg": "deg", "_px": "px", "_min": "min"}


def field_unit(name: str) -> str:
    """The unit a field's name states (``max_depth_m`` -> "m"), or ""."""
    return next((unit for suffix, unit in UNIT_SUFFIXES.items() if name.endswith(suffix)), "")


def _summary(cls) -> str:
    doc = (cls.__doc__ or "").strip().split("\n\n", 1)[0]
    return " ".join(doc.split())


def _wrap(text: str, width: int = 96) -> list[str]:
    import textwrap

    return ["# " + line for line in textwrap.wrap(text, width - 2)] if text else []


def dumps_commented_toml(config) -> str:
    """``config`` as TOML with each section's summary and, above each field, its comment, its
    unit (from the name's suffix) and its default; a value that differs from the default says
    so."""
    from vehrecon_jax.config import toml_value

    defaults = type(config)()
    lines = [
        "# vehrecon_jax configuration: every field, its meaning and its default. Copy, edit",
        "# and pass with --config FILE; keys left out keep their defaults.",
        "",
    ]

    def field_lines(obj, default_obj) -> list[str]:
        out = []
        comments = field_comments(type(obj))
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                continue
            default = getattr(default_obj, f.name)
            note = f"default {toml_value(default)}"
            unit = field_unit(f.name)
            if unit and f"[{unit}]" not in comments[f.name]:
                note = f"unit {unit}; {note}"
            if value != default:
                note = "changed; " + note
            comment = comments[f.name]
            out.extend(_wrap(f"{comment} ({note})" if comment else f"({note})"))
            out.append(f"{f.name} = {toml_value(value)}")
        return out

    lines.extend(field_lines(config, defaults))
    for f in dataclasses.fields(config):
        section = getattr(config, f.name)
        if not dataclasses.is_dataclass(section):
            continue
        lines.append("")
        lines.extend(_wrap(_summary(type(section))))
        lines.append(f"[{f.name}]")
        lines.extend(field_lines(section, getattr(defaults, f.name)))
    return "\n".join(lines) + "\n"
