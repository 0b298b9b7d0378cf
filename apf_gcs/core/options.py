"""Options as types: each command's options are a frozen dataclass, and the
metadata of its fields (flag, unit, help, default, parser) makes everything
else: the argparse parser, ``--params`` files, the configuration written into
``summary.json`` and the reference tables of the docs.

A field is declared with :func:`option` (a leaf: one flag) or :func:`group` (a
nested dataclass of leaves, one argparse group). Leaves are addressed by their
*key*, the field's name: unique within a command, unit-suffixed
(``v_max_m_s``), and the same in a params file, a summary and ``fly(**kw)``.

Resolution, in order: the command line, then the ``--params`` file for what it
left unset, then the field's default. A ``--params`` YAML file sets any option
by its key (``v_max_m_s: 1.4``) or its flag's name (``v-max: 1.4``); each value
goes through the option's own parser. A key that belongs to another command
only is ignored with a note, so that one file serves several commands.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, TypeVar

from .argtypes import OneLineParser
from .errors import ConfigError
from .files import parse_yaml, read_bounded

T = TypeVar("T")
MAX_PARAMS_BYTES = 1 << 20
# a summary.json given as --params reproduces the flight, not where it wrote or how it printed
NOT_FROM_SUMMARY = frozenset({"log_dir", "json", "quiet"})


@dataclass(frozen=True)
class Opt:
    """What a leaf's flag is: its parser (text -> value), and how it is shown."""

    flag: str | None  # None: a positional argument
    help: str
    parse: Callable[[str], Any] = str
    unit: str = ""
    choices: tuple | None = None
    default_doc: str | None = None  # how a None default is derived at run time
    repeatable: bool = False
    switch: bool = False  # a store_true flag
    show: Callable[[Any], Any] | None = None  # the value as a params file or summary writes it


def option(flag: str | None, default: Any, help: str, *, parse: Callable[[str], Any] = str, unit: str = "",
           choices: tuple | None = None, default_doc: str | None = None, repeatable: bool = False,
           switch: bool = False, show: Callable[[Any], Any] | None = None) -> Any:
    """A leaf field: one flag."""
    opt = Opt(flag, help, parse, unit, choices, default_doc, repeatable, switch, show)
    return field(default=default, metadata={"opt": opt})


def group(cls: type, title: str) -> Any:
    """A nested dataclass of leaves: one argparse group, titled."""
    return field(default_factory=cls, metadata={"group": title})


@dataclass(frozen=True)
class Leaf:
    key: str
    opt: Opt
    default: Any
    path: tuple[str, ...]  # the field names from the command's class down to the leaf
    group: str  # its argparse group's title ("" for the command's own)

    def default_text(self) -> str:
        if self.opt.default_doc is not None:
            return self.opt.default_doc
        if self.default is None or self.default is False:
            return ""
        if isinstance(self.default, float):
            return f"{self.default:g}"
        return str(self.opt.show(self.default) if self.opt.show else self.default)


def leaves(cls: type, _path: tuple[str, ...] = (), _group: str = "") -> Iterator[Leaf]:
    """Every leaf of a command's options class, groups flattened, in declaration order."""
    for f in fields(cls):
        if "group" in f.metadata:
            assert f.default_factory is not dataclasses.MISSING  # a group is built by its class
            yield from leaves(f.default_factory, _path + (f.name,), f.metadata["group"])  # type: ignore[arg-type]
        elif "opt" in f.metadata:
            yield Leaf(f.name, f.metadata["opt"], f.default, _path + (f.name,), _group)


def leaf_map(cls: type) -> dict[str, Leaf]:
    return {leaf.key: leaf for leaf in leaves(cls)}


# --- building an instance --------------------------------------------------------------
def build(cls: type[T], values: Mapping[str, Any]) -> T:
    """An instance of ``cls`` with the leaves' values by key (the others at their defaults)."""
    kwargs: dict[str, Any] = {}
    for f in fields(cls):  # type: ignore[arg-type]
        if "group" in f.metadata:
            kwargs[f.name] = build(f.default_factory, values)  # type: ignore[arg-type]
        elif f.name in values:
            kwargs[f.name] = values[f.name]
    return cls(**kwargs)


def flat(obj: Any) -> dict[str, Any]:
    """Every leaf's value by key."""
    out: dict[str, Any] = {}
    for f in fields(obj):
        value = getattr(obj, f.name)
        if "group" in f.metadata:
            out.update(flat(value))
        elif "opt" in f.metadata:
            out[f.name] = value
    return out


def with_values(obj: T, **values: Any) -> T:
    """A copy of ``obj`` with some leaves changed, wherever they are in its groups."""
    current = flat(obj)
    unknown = set(values) - set(current)
    if unknown:
        raise KeyError(f"not options of {type(obj).__name__}: {', '.join(sorted(unknown))}")
    return build(type(obj), {**current, **values})


def convert(leaf: Leaf, value: Any, where: str) -> Any:
    """A value from a params file or a keyword argument, through the option's own parser."""
    o = leaf.opt
    if o.switch:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: must be true or false, got {value!r}")
        return value
    if o.repeatable:
        items = value if isinstance(value, (list, tuple)) and not isinstance(value, str) else [value]
        return tuple(convert(dataclasses.replace(leaf, opt=dataclasses.replace(o, repeatable=False)), v, where)
                     for v in items)
    if isinstance(value, (bool, dict, list)) or value is None:
        raise ConfigError(f"{where}: must be a single value, got {value!r}")
    try:
        converted = o.parse(str(value))
    except (argparse.ArgumentTypeError, ValueError, OverflowError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if o.choices is not None and converted not in o.choices:
        raise ConfigError(f"{where}: must be one of {', '.join(map(str, o.choices))}, got {value!r}")
    return converted


def from_values(cls: type[T], values: Mapping[str, Any], what: str) -> T:
    """An instance from keyword values (``fly(**options)``): each converted as a params file's would be,
    None meaning the default; an unknown key is a ConfigError naming the known ones."""
    known = leaf_map(cls)
    out: dict[str, Any] = {}
    for key, value in values.items():
        leaf = known.get(key)
        if leaf is None:
            raise ConfigError(f"{key}: not an option of {what} (known: {', '.join(known)})")
        if value is None:
            continue
        text_like = isinstance(value, (str, int, float)) or leaf.opt.switch or (
            leaf.opt.repeatable and isinstance(value, (list, tuple)))
        out[key] = convert(leaf, value, key) if text_like else value  # a Path, a target: as given
    return build(cls, out)


# --- the command line and params files ---------------------------------------------------
def parser(cls: type, prog: str, description: str, version: str | None = None) -> OneLineParser:
    """An argparse parser for every leaf of ``cls``, with ``--params``; defaults stay None here,
    so that a params file can tell what the command line left unset."""
    p = OneLineParser(prog=prog, description=description)
    if version is not None:
        p.add_argument("--version", action="version", version=f"%(prog)s {version}")
    groups: dict[str, Any] = {}
    for leaf in leaves(cls):
        o = leaf.opt
        g = p if not leaf.group else groups.setdefault(leaf.group, p.add_argument_group(leaf.group))
        shown = leaf.default_text()
        text = o.help + (f" [{o.unit}]" if o.unit else "") + (f" (default {shown})" if shown else "")
        text = text.replace("%", "%%")
        if o.flag is None:
            g.add_argument(leaf.key, type=o.parse, help=text)
        elif o.switch:
            g.add_argument(o.flag, dest=leaf.key, action="store_true", default=None, help=text)
        else:
            metavar = None if o.choices else o.flag.lstrip("-").replace("-", "_").upper()
            g.add_argument(o.flag, dest=leaf.key, type=o.parse, default=None, choices=o.choices, help=text,
                           action="append" if o.repeatable else "store", metavar=metavar)
    p.add_argument("--params", type=Path, help="YAML file setting any option by its key or flag name (flags win)")
    return p


def params_doc(path: Path) -> dict:
    """A params file's mapping (or a flight's summary.json: its configuration)."""
    try:
        doc = parse_yaml(read_bounded(path, MAX_PARAMS_BYTES).decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: cannot read parameter file: not UTF-8 text") from None
    except ValueError as exc:
        raise ConfigError(f"{path}: parameter file: {exc}") from None
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: a parameter file must be a mapping of option: value")
    if isinstance(doc.get("config"), dict) and "exit_code" in doc:  # a flight's summary.json
        return {k: v for k, v in doc["config"].items() if k not in NOT_FROM_SUMMARY and v is not None}
    return doc


def key_of(name: Any, known: Mapping[str, Leaf]) -> str | None:
    """An option's key from a params file's name: its key, or its flag's name."""
    if not isinstance(name, str):
        return None
    if name in known:
        return name
    flag = "--" + name.replace("_", "-")
    return next((k for k, leaf in known.items() if leaf.opt.flag == flag), None)


def resolve(cls: type[T], args: argparse.Namespace, what: str, notes: list[str] | None = None,
            elsewhere: Mapping[str, Leaf] | None = None) -> T:
    """The command line, then the ``--params`` file for what it left unset, then the defaults.
    ``elsewhere``: the other commands' leaves (their keys are ignored here, with a note)."""
    known = leaf_map(cls)
    values = {k: getattr(args, k) for k in known if getattr(args, k, None) is not None}
    for k in values:
        if known[k].opt.repeatable:
            values[k] = tuple(values[k])
    path = getattr(args, "params", None)
    if path:
        others = dict(elsewhere or {})
        for name, value in params_doc(path).items():
            key = key_of(name, known)
            if key is None:
                if key_of(name, others) is not None:
                    if notes is not None:
                        notes.append(f"{path}: {name}: not an option of {what}: ignored")
                    continue
                raise ConfigError(f"{path}: {name}: unknown parameter (known: {', '.join(known)})")
            if key not in values:  # the command line wins
                values[key] = convert(known[key], value, f"{path}: {name}")
    return build(cls, values)


def for_summary(obj: Any) -> dict[str, Any]:
    """The options as JSON values, keyed as a params file takes them back."""
    known = leaf_map(type(obj))
    out: dict[str, Any] = {}
    for key, v in flat(obj).items():
        show = known[key].opt.show
        if v is not None and show is not None:
            v = [show(x) for x in v] if known[key].opt.repeatable else show(v)
        elif isinstance(v, Path):
            v = str(v.resolve())
        elif isinstance(v, tuple):
            v = list(v)
        elif isinstance(v, float) and not math.isfinite(v):
            v = str(v)  # 'inf' (a dead zone): JSON has no infinity, the parser takes the text
        out[key] = v
    return out


def markdown_table(cls: type) -> str:
    """The reference table of a command's options, made from its class."""
    rows = ["| option | key (params file) | default | unit | meaning |", "|---|---|---|---|---|"]
    bar = "\\|"
    for leaf in leaves(cls):
        o = leaf.opt
        name = f"`{o.flag}`" if o.flag else f"`{leaf.key.upper()}`"
        choice = f" ({bar.join(map(str, o.choices))})" if o.choices else ""
        default, meaning = leaf.default_text().replace("|", bar), o.help.replace("|", bar)
        rows.append(f"| {name} | `{leaf.key}` | {default} | {o.unit} | {meaning}{choice} |")
    return "\n".join(rows)

