"""The configuration tree as text: a scenario's every key as TOML (``warp-paper scenarios
--show``), and the table of every key for the README, both read from the tree's fields."""

from __future__ import annotations

import dataclasses
import json

from .config import TABLES, ScenarioConfig
from .mesh_config import MESH_KEYS

__all__ = ["show_config", "config_table", "toml_value"]


def toml_value(value) -> str:
    """A TOML inline value of a configuration value (numbers, strings, lists, tables)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string: JSON's escapes are TOML's
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"no TOML value for {value!r}")


def _meaning(doc: str, unit: str) -> str:
    return f"{doc} [{unit}]" if unit else doc


def _shown_keys(name: str, table) -> list:
    """The fields of a table that --show prints: for [mesh], those of its kind."""
    fields = dataclasses.fields(table)
    if name == "mesh":
        keys = MESH_KEYS[table.kind] | {"kind"}
        fields = [f for f in fields if f.name in keys]
    return fields


def show_config(settings: ScenarioConfig) -> str:
    """Every key of ``settings`` as a TOML file, each with a comment saying what it means; a key
    that is unset is a comment. The text loads as the same configuration."""
    lines = [f"description = {toml_value(settings.description)}"]
    for name in TABLES:
        table = getattr(settings, name)
        lines += ["", f"[{name}]"]
        for f in _shown_keys(name, table):
            value = getattr(table, f.name)
            meaning = _meaning(f.metadata["doc"], f.metadata["unit"])
            if value is None:
                lines.append(f"# {f.name}: {meaning}")
            else:
                lines += [f"# {meaning}", f"{f.name} = {toml_value(value)}"]
    return "\n".join(lines) + "\n"


def config_table() -> str:
    """The Markdown table of every key of every table: its default and what it means."""
    rows = ["| key | default | meaning |", "| --- | --- | --- |"]
    for name, table in TABLES.items():
        for key, default, doc, unit in table.describe():
            shown = "unset" if default is None else f"`{toml_value(default)}`"
            rows.append(f"| `{name}.{key}` | {shown} | {_meaning(doc, unit)} |")
    return "\n".join(rows) + "\n"
