"""The generated config and CLI references list every setting and every command and flag,
checked against lists built here independently (``dataclasses.fields`` walked, the argparse
tree walked); and the checks catch a setting, a command or a flag that the page lacks."""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import textwrap
import typing

import pytest

from learner.app.cli.main import build_parser
from learner.contract.config import PPOConfig, TrainConfig
from tests.docs.site_build import ROOT
from tests.support.scripts import load_script


def _load_generator():
    return load_script(ROOT / "docs/gen_reference.py", "gen_reference")


gen = _load_generator()


# -- config --------------------------------------------------------------------------------


def expected_settings(cls: type, prefix: str = "") -> dict[str, object]:
    """Every leaf setting of ``cls`` and its default, dotted as in a YAML config file."""
    out: dict[str, object] = {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            out.update(expected_settings(hints[f.name], f"{prefix}{f.name}."))
        elif f.default is not dataclasses.MISSING:
            out[prefix + f.name] = f.default
        else:
            out[prefix + f.name] = f.default_factory()
    return out


_ROW = re.compile(r'^\| <span id="([^"]+)"></span>`[^`]+` \| (.*) \|$', re.M)


def config_rows(page: str) -> dict[str, list[str]]:
    """The page's table rows by key: [type, default, description] as written."""
    rows = {}
    for m in _ROW.finditer(page):
        cells = re.split(r"(?<!\\) \| ", m.group(2))
        rows[m.group(1)] = cells
    return rows


def config_problems(page: str, cls: type) -> list[str]:
    rows = config_rows(page)
    problems = []
    for key, default in expected_settings(cls).items():
        if key not in rows:
            problems.append(f"{key}: missing")
        elif rows[key][1].replace("\\|", "|") != f"`{json.dumps(default)}`":
            problems.append(f"{key}: default {rows[key][1]} is not {json.dumps(default)}")
    problems += [f"{key}: not a setting" for key in rows if key not in expected_settings(cls)]
    return problems


def test_config_reference_lists_every_setting_with_its_default():
    page = gen.config_reference(TrainConfig)
    assert config_problems(page, TrainConfig) == []
    assert len(config_rows(page)) == len(expected_settings(TrainConfig)) > 50


def test_config_reference_shows_the_comments_of_the_source():
    """Every field with a comment on its line or the lines above it has a description."""
    rows = config_rows(gen.config_reference(TrainConfig))
    assert "Adam learning rate" in rows["ppo.lr"][2]  # the comment block above
    assert "clip range" in rows["ppo.clip_eps"][2]  # a comment inside the parentheses
    assert rows["scenes"][2] == "M parallel scenes (Sec. 4.1)"  # beside
    assert rows["ppo.clip_eps"][0] == "`float \\| None`"
    described = sum(bool(cells[2]) for cells in rows.values())
    assert described >= 0.8 * len(rows)


@dataclasses.dataclass
class _PPOWithMore(PPOConfig):
    # a setting added under ppo, documented
    # over two lines
    new_ppo_knob: float = 0.25


@dataclasses.dataclass
class _ConfigWithMore(TrainConfig):
    new_knob: int = 7  # a setting added at the top level
    ppo: _PPOWithMore = dataclasses.field(default_factory=_PPOWithMore)


def test_a_new_setting_shows_up_and_a_page_without_it_fails():
    page = gen.config_reference(_ConfigWithMore)
    assert config_problems(page, _ConfigWithMore) == []
    rows = config_rows(page)
    assert rows["new_knob"] == ["`int`", "`7`", "a setting added at the top level"]
    assert rows["ppo.new_ppo_knob"][2] == "a setting added under ppo, documented over two lines"
    assert rows["ppo.lr"][2] == config_rows(gen.config_reference(TrainConfig))["ppo.lr"][2]
    stale = gen.config_reference(TrainConfig)  # the page before the settings were added
    missing = sorted(config_problems(stale, _ConfigWithMore))
    assert missing == ["new_knob: missing", "ppo.new_ppo_knob: missing"]


def test_a_wrong_default_fails():
    page = gen.config_reference(TrainConfig).replace("`3000000`", "`3`", 1)
    assert config_problems(page, TrainConfig) == ["steps: default `3` is not 3000000"]


def test_comments_are_read_above_beside_and_inside(tmp_path, monkeypatch):
    source = textwrap.dedent(
        '''
        from dataclasses import dataclass

        @dataclass
        class Section:
            """A section."""

            plain: int = 1
            beside: str = "a|b"  # uses <angle> brackets, a | pipe and *stars*
            # above, first line
            # above, second line
            above: float = 0.5  # and beside
            inside: float | None = (
                None  # inside the parentheses
            )

            # not a field's comment: a blank line follows

            def method(self):  # not a field
                pass
        '''
    )
    (tmp_path / "docs_fixture_section.py").write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    module = __import__("docs_fixture_section")
    comments = gen.field_comments(module.Section)
    assert comments == {
        "beside": "uses <angle> brackets, a | pipe and *stars*",
        "above": "above, first line above, second line and beside",
        "inside": "inside the parentheses",
    }
    assert gen.class_docstring(module.Section) == "A section."
    row = next(
        line for line in gen.config_reference(module.Section).splitlines() if "beside" in line
    )
    assert row.endswith(
        '| `str` | `"a\\|b"` | uses &lt;angle&gt; brackets, a \\| pipe and \\*stars\\* |'
    )


# -- CLI -----------------------------------------------------------------------------------


def expected_commands(parser: argparse.ArgumentParser) -> dict[str, set[str]]:
    """Every command (``mpo``, ``mpo train``, ``mpo plot curves``...) and its arguments:
    option strings, and positionals by metavar or name; ``-h`` left out."""
    out = {}

    def walk(p):
        args = set()
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for child in action.choices.values():
                    walk(child)
            elif not isinstance(action, argparse._HelpAction):
                args |= set(action.option_strings) or {action.metavar or action.dest}
        out[p.prog] = args

    walk(parser)
    return out


_SECTION = re.compile(r"^#{2,4} `([^`]+)`$", re.M)


def cli_sections(page: str) -> dict[str, tuple[str, set[str]]]:
    """The page's commands: (the section's text, the arguments in its argument table)."""
    parts = _SECTION.split(page)
    sections = {}
    for prog, body in zip(parts[1::2], parts[2::2], strict=True):
        table = body.split("| Argument |", 1)[1] if "| Argument |" in body else ""
        args = set()
        for line in table.splitlines()[2:]:
            if not line.startswith("| "):
                break
            first = re.split(r"(?<!\\) \| ", line[2:])[0]
            args |= {a.replace("\\|", "|") for a in re.findall(r"`([^`]+)`", first)}
        sections[prog] = (body, args)
    return sections


def cli_problems(page: str, parser: argparse.ArgumentParser) -> list[str]:
    sections = cli_sections(page)
    problems = []
    for prog, args in expected_commands(parser).items():
        if prog not in sections:
            problems.append(f"{prog}: missing")
            continue
        body, shown = sections[prog]
        if f"usage: {prog}" not in body:
            problems.append(f"{prog}: no usage")
        problems += [f"{prog} {a}: missing" for a in sorted(args - shown)]
        problems += [f"{prog} {a}: not an argument" for a in sorted(shown - args)]
    return problems


def test_cli_reference_lists_every_command_and_flag():
    parser = build_parser()
    page = gen.cli_reference(parser)
    assert cli_problems(page, parser) == []
    commands = expected_commands(parser)
    assert {"mpo", "mpo train", "mpo plot curves", "mpo serve"} <= set(commands)
    assert "--scenes" in cli_sections(page)["mpo train"][1]
    # each subcommand is listed, with its help, in the table of its parent
    assert "| [`train`](#mpo-train) | train policies" in page


def _subparsers(parser: argparse.ArgumentParser) -> argparse._SubParsersAction:
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))


def test_a_new_command_and_flag_show_up_and_a_page_without_them_fails():
    stale = gen.cli_reference(build_parser())
    parser = build_parser()
    new = _subparsers(parser).add_parser("doctor", help="check the installation")
    new.add_argument("--deep", action="store_true", help="also start <ray>")
    _subparsers(parser).choices["train"].add_argument("--new-flag", type=int, default=3)
    page = gen.cli_reference(parser)
    assert cli_problems(page, parser) == []
    assert "| `--deep` |  |  | also start &lt;ray&gt; |" in page
    assert "| `--new-flag` | `NEW_FLAG` | `3` |  |" in page
    assert cli_problems(stale, parser) == ["mpo train --new-flag: missing", "mpo doctor: missing"]


@pytest.mark.parametrize("prog", ["mpo train", "mpo plot video"])
def test_cli_usage_is_the_usage_argparse_prints(prog):
    parser = build_parser()
    for name in prog.split()[1:]:
        parser = _subparsers(parser).choices[name]
    body = cli_sections(gen.cli_reference(build_parser()))[prog][0]
    usage = body.split("```text\n", 1)[1].split("\n```", 1)[0]
    assert usage.split() == parser.format_usage().split()
