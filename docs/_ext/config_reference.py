"""``{config-reference}``: the table of every configuration key, built from the code at build time.

The keys and defaults come from :func:`torchlatent.cli.config.schema`; the allowed values of a run
key from ``CHOICES`` and its description from the comment beside it in ``DEFAULTS``; a method's
keys (``method.<section>.<option>``) from its :class:`~torchlatent.methods.options.Option`
declarations (default, kind, choices, low/high, help). Nothing here is written a second time.
"""

from __future__ import annotations

import inspect
import json
import re

from docutils import nodes
from sphinx.util.docutils import SphinxDirective


def _comments(source: str) -> dict[str, str]:
    """Dotted key -> the comment on its line, for the keys of the ``DEFAULTS = {...}`` literal."""
    lines = source.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("DEFAULTS"))
    stack: list[tuple[int, str]] = []
    comments = {}
    for line in lines[start + 1:]:
        if line.startswith("}"):
            break
        match = re.match(r'^(\s*)"(\w+)":\s*(.*)$', line)
        if not match:
            continue
        indent, key, rest = len(match[1]), match[2], match[3]
        while stack and stack[-1][0] >= indent:
            stack.pop()
        dotted = ".".join([k for _, k in stack] + [key])
        if "#" in rest:
            comments[dotted] = rest.split("#", 1)[1].strip()
        if rest.split("#", 1)[0].rstrip().endswith("{"):
            stack.append((indent, key))
    return comments


def _value(value) -> str:
    return json.dumps(value) if not isinstance(value, str) else (value if value else '""')


def _run_rows(tree: dict, choices: dict, comments: dict, free_form, prefix="") -> list[tuple]:
    rows = []
    for key, value in tree.items():
        dotted = prefix + key
        if dotted == "method" or (isinstance(value, dict) and dotted not in free_form):
            rows += _run_rows({k: v for k, v in value.items() if not isinstance(v, dict) or dotted != "method"},
                              choices, comments, free_form, dotted + ".")
            continue
        allowed = " | ".join(choices[dotted]) if dotted in choices else type(value).__name__
        rows.append((dotted, allowed, _value(value), comments.get(dotted, "")))
    return rows


def _method_rows() -> list[tuple]:
    from torchlatent.methods import config_section, registry

    rows = []
    for name, cls in registry().items():
        for key, option in cls.declared_options().items():
            allowed = option.describe().rsplit(", default ", 1)[0]
            rows.append((f"method.{config_section(name)}.{key}", allowed, _value(option.default), option.help))
    return rows


def _table(rows: list[tuple]) -> nodes.table:
    header = ("key", "type or values", "default", "meaning")
    table = nodes.table(classes=["config-reference"])
    group = nodes.tgroup(cols=len(header))
    table += group
    for width in (25, 20, 15, 40):
        group += nodes.colspec(colwidth=width)
    head, body = nodes.thead(), nodes.tbody()
    group += head
    group += body
    for cells, part in [(header, head)] + [(row, body) for row in rows]:
        line = nodes.row()
        for i, text in enumerate(cells):
            entry = nodes.entry()
            inline = nodes.literal(text=text) if part is body and i in (0, 2) and text else nodes.Text(text)
            entry += nodes.paragraph("", "", inline)
            line += entry
        part += line
    return table


class ConfigReference(SphinxDirective):
    """``{config-reference} run`` (the run, task, output and sweep keys) or ``methods`` (every
    registered method's options)."""

    required_arguments = 1

    def run(self):
        from torchlatent.cli import config

        if self.arguments[0] == "run":
            tree = {k: v for k, v in config.schema().items()}
            rows = _run_rows(tree, config.CHOICES, _comments(inspect.getsource(config)), config.FREE_FORM)
        elif self.arguments[0] == "methods":
            rows = _method_rows()
        else:
            raise self.error(f"config-reference takes run or methods, got {self.arguments[0]!r}")
        return [_table(rows)]


def setup(app):
    app.add_directive("config-reference", ConfigReference)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
