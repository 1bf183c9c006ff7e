"""The reference pages that are generated so they cannot drift from the code:

- ``config_reference(TrainConfig)``: every key of a training config, as dotted paths
  (``ppo.lr``), with its type, its default and the comment beside it in the source;
- ``cli_reference(build_parser())``: every command of ``mpo``, its usage and its flags.

Both return Markdown; ``docs/hooks.py`` puts them on the site. ``python docs/gen_reference.py
config|cli`` prints one.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import io
import json
import re
import sys
import textwrap
import tokenize
import types
import typing
from pathlib import Path
from typing import Any

USAGE_WIDTH = 88  # columns of the usage blocks, fixed so the page does not follow the terminal


# -- Markdown helpers ------------------------------------------------------------------------

_CODE_SPAN = re.compile(r"(`+)(.+?)\1")


def md_text(text: str, table: bool = False) -> str:
    """``text`` as Markdown that shows it as written: ``<id>`` stays visible (not an HTML
    tag), ``*`` and ``_`` stay literal; backtick spans are kept as code. In a table cell the
    pipes are escaped and line breaks become spaces."""
    out, pos = [], 0
    for m in _CODE_SPAN.finditer(text):
        out.append(_escape(text[pos : m.start()]))
        out.append(m.group(0))
        pos = m.end()
    out.append(_escape(text[pos:]))
    result = "".join(out)
    if table:
        result = result.replace("|", "\\|").replace("\n", " ")
    return result


def _escape(text: str) -> str:
    text = text.replace("\\", "\\\\").replace("&", "&amp;")
    text = text.replace("<", "&lt;").replace(">", "&gt;")
    return re.sub(r"([*_\[\]])", r"\\\1", text)


def code(text: str, table: bool = False) -> str:
    """``text`` as one code span (a longer fence when it holds backticks)."""
    fence = "``" if "`" in text else "`"
    pad = " " if text.startswith("`") or text.endswith("`") else ""
    span = f"{fence}{pad}{text}{pad}{fence}"
    return span.replace("|", "\\|") if table else span


# -- The config reference --------------------------------------------------------------------


@dataclasses.dataclass
class ConfigKey:
    """One setting: its dotted key, its type, its default (a YAML/JSON value) and its
    documentation (the comments beside the field in the source)."""

    key: str
    type: str
    default: Any
    doc: str


def field_comments(cls: type) -> dict[str, str]:
    """The comments of each field of the dataclass ``cls`` (and of the dataclasses it
    inherits from), read from the source: the block of comment lines right above the field,
    then the comments on the field's own lines. A field without comments is left out."""
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if dataclasses.is_dataclass(klass):
            out.update({k: v for k, v in _own_field_comments(klass).items() if v})
    return out


def _own_field_comments(cls: type) -> dict[str, str]:
    try:
        source_file = inspect.getsourcefile(cls)
        source = Path(source_file).read_text() if source_file else None
    except (OSError, TypeError):
        source = None
    if source is None:
        return {}
    comments: dict[int, str] = {}  # line -> comment text
    alone: set[int] = set()  # lines that hold only a comment
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            line = tok.start[0]
            comments[line] = tok.string.lstrip("#").strip()
            if not tok.line[: tok.start[1]].strip():
                alone.add(line)
    node = _class_node(ast.parse(source), cls.__qualname__)
    if node is None:
        return {}
    out: dict[str, str] = {}
    for stmt in node.body:
        if not (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)):
            continue
        above, line = [], stmt.lineno - 1
        while line in alone:
            above.insert(0, comments[line])
            line -= 1
        beside = [comments[n] for n in range(stmt.lineno, stmt.end_lineno + 1) if n in comments]
        out[stmt.target.id] = " ".join(above + beside)
    return out


def class_docstring(cls: type) -> str:
    """The docstring written in the class's source ("" without one: not the signature that
    ``dataclass`` puts in ``__doc__``)."""
    try:
        source_file = inspect.getsourcefile(cls)
        source = Path(source_file).read_text() if source_file else None
    except (OSError, TypeError):
        return ""
    node = _class_node(ast.parse(source), cls.__qualname__) if source else None
    return (ast.get_docstring(node) or "") if node else ""


def _class_node(tree: ast.Module, qualname: str) -> ast.ClassDef | None:
    body: list[ast.stmt] = tree.body
    node = None
    for part in qualname.split("."):
        node = next((n for n in body if isinstance(n, ast.ClassDef) and n.name == part), None)
        if node is None:
            return None
        body = node.body
    return node


def type_name(hint: Any) -> str:
    """A type hint as it reads in the source: ``float | None``, ``int``, ``dict``."""
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        return " | ".join(type_name(a) for a in typing.get_args(hint))
    if hint is type(None):
        return "None"
    if isinstance(hint, type) and not typing.get_args(hint):
        return hint.__name__
    return str(hint).replace("typing.", "")


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def config_keys(cls: type, prefix: str = "") -> list[ConfigKey]:
    """Every leaf setting of the dataclass ``cls``, nested dataclasses walked (their keys
    dotted, as in a YAML config file)."""
    hints = typing.get_type_hints(cls)
    comments = field_comments(cls)
    keys = []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        if dataclasses.is_dataclass(hint):
            keys += config_keys(hint, f"{prefix}{f.name}.")
        else:
            doc = comments.get(f.name, "")
            keys.append(ConfigKey(f"{prefix}{f.name}", type_name(hint), _default(f), doc))
    return keys


def yaml_value(value: Any) -> str:
    """A default as it is written in a YAML config file (JSON, which YAML reads)."""
    if value is dataclasses.MISSING:
        return "(required)"
    try:
        return json.dumps(value)
    except TypeError:
        return repr(value)


def config_reference(cls: type) -> str:
    """The config reference page of ``cls`` (``TrainConfig``): a table per section, the top
    level first, then each nested dataclass in field order."""
    hints = typing.get_type_hints(cls)
    lines = [
        "# Configuration reference",
        "",
        "Every setting of a training run: the keys of a `--config` YAML file, dotted here as "
        "they nest there (`ppo.lr` is `lr:` under `ppo:`). `mpo train` flags override the "
        "file, which overrides these defaults; `TrainConfig.from_dict` rejects an unknown key, "
        "a wrong type or a value out of range with one line naming the key.",
        "",
        f"Generated from `{cls.__module__}.{cls.__qualname__}` when the site is built.",
        "",
    ]
    sections: list[tuple[str, type]] = [("", cls)]
    sections += [
        (f.name, hints[f.name])
        for f in dataclasses.fields(cls)
        if dataclasses.is_dataclass(hints[f.name])
    ]
    comments = field_comments(cls)
    for name, section_cls in sections:
        if name:
            lines += [f"## `{name}`", ""]
            doc = class_docstring(section_cls)
            extra = comments.get(name, "")
            for text in (doc, extra):
                if text:
                    lines += [md_text(_one_paragraph(text)), ""]
            keys = config_keys(section_cls, f"{name}.")
        else:
            lines += ["## Top level", ""]
            keys = [k for k in config_keys(cls) if "." not in k.key]
        lines += ["| Key | Type | Default | Description |", "| --- | --- | --- | --- |"]
        for k in keys:
            cells = [
                f'<span id="{k.key}"></span>{code(k.key)}',
                code(k.type, table=True),
                code(yaml_value(k.default), table=True),
                md_text(k.doc, table=True),
            ]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def _one_paragraph(text: str) -> str:
    return " ".join(textwrap.dedent(text).split())


# -- The CLI reference -----------------------------------------------------------------------


def subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, argparse.ArgumentParser]]:
    """The commands under ``parser``, depth first: (``"mpo plot curves"``, its parser)."""
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in dict.fromkeys(action.choices.values()):  # aliases once
                out.append((child.prog, child))
                out += subcommands(child)
    return out


def _helps(parser: argparse.ArgumentParser) -> dict[str, str]:
    """The one-line help of each subcommand of ``parser``, by its name."""
    formatter = argparse.HelpFormatter(parser.prog, width=USAGE_WIDTH)
    out = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                out[choice.dest] = formatter._expand_help(choice) if choice.help else ""
    return out


def usage(parser: argparse.ArgumentParser) -> str:
    formatter = argparse.HelpFormatter(parser.prog, width=USAGE_WIDTH)
    formatter.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups)
    return formatter.format_help().strip()


def _flag_rows(parser: argparse.ArgumentParser) -> list[list[str]]:
    formatter = argparse.HelpFormatter(parser.prog, width=USAGE_WIDTH)
    rows = []
    for action in parser._actions:
        if action.help == argparse.SUPPRESS or isinstance(
            action, argparse._SubParsersAction | argparse._HelpAction
        ):
            continue
        if action.option_strings:
            names = ", ".join(code(s) for s in action.option_strings)
        else:
            names = code(action.metavar or action.dest, table=True)
        if action.nargs == 0:
            value = ""
        elif action.choices is not None:
            value = "{" + ", ".join(str(c) for c in action.choices) + "}"
        else:
            value = formatter._metavar_formatter(action, action.dest.upper())(1)[0]
            if action.nargs in ("+", "*"):
                value += " ..."
        default = action.default
        if action.nargs == 0 or default in (None, argparse.SUPPRESS):
            shown = "required" if action.required and action.option_strings else ""
        else:
            shown = code(str(default), table=True)
        help_text = formatter._expand_help(action) if action.help else ""
        rows.append(
            [
                names,
                code(value, table=True) if value else "",
                shown,
                md_text(help_text, table=True),
            ]
        )
    return rows


def cli_reference(parser: argparse.ArgumentParser) -> str:
    """The CLI reference page: for ``parser`` and every subcommand, its description, its
    usage and a table of its arguments."""
    lines = [
        f"# Command line: `{parser.prog}`",
        "",
        f"Every command of `{parser.prog}` with its arguments, generated from its argparse "
        f"parsers when the site is built (`{parser.prog} COMMAND --help` prints the same; "
        "every command takes `-h`/`--help`). A bad value ends a command with one line "
        "naming it (exit code 2).",
        "",
    ]
    for prog, p in [(parser.prog, parser), *subcommands(parser)]:
        depth = prog.count(" ")
        lines += [f"{'#' * min(depth + 2, 4)} `{prog}`", ""]
        if p.description:
            lines += [md_text(_one_paragraph(p.description)), ""]
        lines += ["```text", usage(p), "```", ""]
        helps = _helps(p)
        if helps:
            lines += ["| Command | What it does |", "| --- | --- |"]
            for name, text in helps.items():
                anchor = f"{prog} {name}".replace(" ", "-").lower()
                lines.append(f"| [`{name}`](#{anchor}) | {md_text(text, table=True)} |")
            lines.append("")
        rows = _flag_rows(p)
        if rows:
            lines += ["| Argument | Value | Default | Description |", "| --- | --- | --- | --- |"]
            lines += ["| " + " | ".join(row) + " |" for row in rows]
            lines.append("")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    what = argv[0] if argv else ""
    if what == "config":
        from learner.contract.config import TrainConfig

        print(config_reference(TrainConfig))
    elif what == "cli":
        from learner.app.cli.main import build_parser

        print(cli_reference(build_parser()))
    else:
        print("usage: python docs/gen_reference.py config|cli", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
