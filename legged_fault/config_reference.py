"""The configuration reference page, generated from the config dataclasses.

    python -m legged_fault.config_reference > docs/configuration_reference.md

lists every field of `TrainCfg`, recursively, as the dotted key that `--set` and the experiment
files take, with its type, its default, the value `experiments/cpu.yaml` gives it where that
differs, and the comment the dataclass source has on the field's line or on the lines just above
it. `tests/test_docs.py` regenerates the page and fails when the committed one differs.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import io
import textwrap
import tokenize
from functools import cache
from pathlib import Path
from typing import Any

from legged_fault.config import to_plain
from legged_fault.train import DEFAULT_EXPERIMENT, StageCfg, TrainCfg, load_experiment

ROOT = Path(__file__).resolve().parent.parent
COMMAND = "python -m legged_fault.config_reference > docs/configuration_reference.md"


@dataclasses.dataclass
class Entry:
    key: str  # dotted, e.g. task.sim.num_envs
    type: str
    default: Any
    meaning: str
    fixed: bool = False  # a function, or a field of a frozen dataclass: shown, not settable


@dataclasses.dataclass
class Section:
    key: str  # the group's dotted key ("" for TrainCfg itself)
    title: str
    doc: str
    entries: list[Entry]


@cache
def _field_comments(cls: type) -> dict[str, str]:
    """Each field's comment in `cls`'s source: the comment lines just above it, then the one on its line(s)."""
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    lines = source.splitlines()
    comments: dict[int, str] = {}  # line number (1-based) -> comment text
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
    found: dict[str, str] = {}
    for node in ast.parse(source).body[0].body:
        if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
            continue
        above = []
        line = node.lineno - 1
        while line >= 1 and lines[line - 1].strip().startswith("#"):
            above.insert(0, comments[line])
            line -= 1
        own = [comments[i] for i in range(node.lineno, (node.end_lineno or node.lineno) + 1) if i in comments]
        found[node.target.id] = "; ".join(part for part in (" ".join(above), " ".join(own)) if part)
    return found


def _class_doc(cls: type) -> str:
    """The first paragraph of a class's own docstring (not the signature dataclasses make up)."""
    doc = cls.__dict__.get("__doc__") or ""
    if not doc or doc.startswith(f"{cls.__name__}("):
        return ""
    return " ".join(inspect.cleandoc(doc).split("\n\n")[0].split())


def _function_meaning(func: Any) -> str:
    """A term function's first docstring line, or its body when that is one or two short statements."""
    doc = inspect.getdoc(func)
    if doc:
        return doc.splitlines()[0]
    try:
        body = ast.parse(textwrap.dedent(inspect.getsource(func))).body[0].body
    except (OSError, TypeError, SyntaxError):
        return ""
    code = "; ".join(ast.unparse(stmt) for stmt in body)
    return f"`{code}`" if len(body) <= 2 and len(code) <= 120 else ""


def _type_name(annotation: Any) -> str:
    return annotation if isinstance(annotation, str) else getattr(annotation, "__name__", str(annotation))


def _is_group(value: Any) -> bool:
    """A config node with keys of its own: a dataclass instance, or a dict (of terms, of params)."""
    return (dataclasses.is_dataclass(value) and not isinstance(value, type)) or isinstance(value, dict)


def _walk(cfg: Any, key: str) -> tuple[list[Entry], list[Section]]:
    """The entries of one group and the sections of the dataclass groups below it. A dict (of reward or
    observation terms, or of a term's params) and the terms inside it stay in their parent's section."""
    if isinstance(cfg, dict):
        items = [(str(name), value, type(value).__name__, "") for name, value in cfg.items()]
        frozen = False
    else:
        comments = _field_comments(type(cfg))
        items = [(f.name, getattr(cfg, f.name), _type_name(f.type), comments.get(f.name, ""))
                 for f in dataclasses.fields(cfg)]
        frozen = type(cfg).__dataclass_params__.frozen
    entries: list[Entry] = []
    below: list[Section] = []
    for name, value, type_name, meaning in items:
        dotted = f"{key}.{name}" if key else name
        if _is_group(value) and (isinstance(cfg, dict) or isinstance(value, dict)):
            more, deeper = _walk(value, dotted)
            entries += more
            below += deeper
        elif _is_group(value):
            below += sections(value, dotted)
        elif callable(value):
            entries.append(Entry(dotted, "function", value, meaning or _function_meaning(value), fixed=True))
        else:
            entries.append(Entry(dotted, type_name, value, meaning, fixed=frozen))
    return entries, below


def sections(cfg: Any, key: str = "") -> list[Section]:
    """The reference of a config tree: one section per dataclass group, in the order of the fields."""
    entries, below = _walk(cfg, key)
    return [Section(key, _where(type(cfg)), _class_doc(type(cfg)), entries), *below]


def _where(cls: type) -> str:
    """`Name` in `path/to/module.py`."""
    path = Path(inspect.getfile(cls)).resolve()
    return f"`{cls.__name__}` in `{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path.name}`"


def _format(value: Any) -> str:
    """A value as an experiment file writes it (YAML flow style), repository paths relative."""
    value = to_plain(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, list):
        return "[" + ", ".join(_format(v) for v in value) + "]"
    if isinstance(value, str):
        if value.startswith(str(ROOT) + "/"):
            value = value[len(str(ROOT)) + 1:]
        return value if value else '""'
    return repr(value)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _flat_values(all_sections: list[Section]) -> dict[str, str]:
    return {e.key: _format(e.default) for s in all_sections for e in s.entries}


def _type_cell(entry: Entry) -> str:
    return f"{entry.type}, fixed" if entry.fixed else entry.type


def render() -> str:
    """The whole page, markdown."""
    tree = sections(TrainCfg())
    experiment = _flat_values(sections(load_experiment(DEFAULT_EXPERIMENT)))
    out = [
        "# Configuration reference",
        "",
        (f"Generated from the config dataclasses by `{COMMAND}`: do not edit by hand. "
         "`tests/test_docs.py` fails when this page and the dataclasses differ; run the command after "
         "changing a config field."),
        "",
        ("Every key below is a dotted path into `legged_fault.train.TrainCfg`, the settings of `legged-fault "
         "train`: give it as `--set KEY=VALUE` (a list as comma-separated values, `--set "
         "task.sim.randomization.foot_friction=0.4,1.0`) or as nested keys in an experiment file. The "
         "commands that build the task alone (`rollout`, `eval`, `play`, `bench`) take the keys under "
         "`task.` without that prefix. *Default* is `TrainCfg()`'s value; *cpu* is the value of "
         f"`experiments/{DEFAULT_EXPERIMENT}.yaml`, what `legged-fault train` runs with no arguments, where it "
         "differs. Entries marked *fixed* (a term's function, or a field of a frozen term) are listed for "
         "reading and cannot be set. How the settings combine: [Configuration](configuration.md)."),
        "",
    ]
    for section in tree:
        if not section.entries:
            continue
        out += [f"## `{section.key}`" if section.key else "## Top level", ""]
        out += [section.title + (f": {section.doc}" if section.doc else ""), ""]
        out += ["| key | type | default | cpu | meaning |", "|---|---|---|---|---|"]
        for e in section.entries:
            default = _format(e.default)
            ours = experiment.get(e.key, default)
            ours_cell = f"`{_cell(ours)}`" if ours != default else ""
            out.append(f"| `{e.key}` | {_cell(_type_cell(e))} | `{_cell(default)}` | {ours_cell} "
                       f"| {_cell(e.meaning)} |")
        out.append("")
    comments = _field_comments(StageCfg)
    out += [
        "## `stages` entries",
        "",
        f"{_where(StageCfg)}: {_class_doc(StageCfg)} Set in an experiment file only, as a list of mappings.",
        "",
        "| field | type | meaning |",
        "|---|---|---|",
    ]
    for f in dataclasses.fields(StageCfg):
        out.append(f"| `stages[i].{f.name}` | {_cell(_type_name(f.type))} | {_cell(comments.get(f.name, ''))} |")
    out.append("")
    return "\n".join(out)


def main() -> int:
    print(render(), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
