"""The paper's reading in one switch: what ``--paper`` sets, and what the paper leaves open.

``vadlab study --paper`` (also ``robustness``, ``detect-eval``, ``sensitivity`` and
``vadlab.Study(paper=True)``) runs the paper's patient reading, its printed gains and
values, its protocol and statistics.  Everything a reimplementation must decide is one row
of ``vadlab/data/paper_reading.toml``: what the paper says, whether it states the value,
the value ``--paper`` uses and vadlab's default.  The commands print the rows the paper
does not state (:func:`unstated_lines`) and docs/assumptions.md's table is generated from
the same rows (:func:`markdown_table`), so the printout and the docs cannot disagree.

Options given on the command line beside ``--paper`` win over it (``--paper --patients
20`` is the paper's reading at 20 patients per scenario).
"""

from __future__ import annotations

import textwrap
import tomllib
from dataclasses import dataclass, replace
from importlib import resources

from vadlab.errors import InputError

#: The commands that take ``--paper``.
COMMANDS = ("study", "robustness", "detect-eval", "sensitivity")

_FILE = "paper_reading.toml"
_KEYS = {"topic", "option", "paper", "stated", "chosen", "default", "alternatives", "reason",
         "commands", "sets"}


@dataclass(frozen=True)
class Reading:
    """One decision: what the paper says and what vadlab runs (see the data file)."""

    topic: str
    option: str
    paper: str
    stated: bool
    chosen: str
    default: str
    alternatives: str
    reason: str
    commands: tuple
    sets: dict


def readings() -> tuple[Reading, ...]:
    """Every row of ``vadlab/data/paper_reading.toml``, in the file's order."""
    try:
        text = resources.files("vadlab").joinpath("data").joinpath(_FILE).read_text(
            encoding="utf-8")
        doc = tomllib.loads(text)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"paper_reading: cannot read vadlab/data/{_FILE} ({exc})") from None
    rows = []
    for k, row in enumerate(doc.get("row", [])):
        unknown = set(row) - _KEYS
        missing = _KEYS - {"sets"} - set(row)
        if unknown or missing:
            raise InputError(f"paper_reading: row {k + 1}: unknown {sorted(unknown)} / "
                             f"missing {sorted(missing)} key(s)")
        bad = set(row["commands"]) - set(COMMANDS)
        if bad:
            raise InputError(f"paper_reading: row {k + 1}: unknown command(s) {sorted(bad)}")
        rows.append(Reading(**{**row, "commands": tuple(row["commands"]),
                               "sets": dict(row.get("sets", {}))}))
    return tuple(rows)


def settings(command: str) -> dict:
    """The fields ``--paper`` sets for ``command`` (``"protocol.x"`` keys for protocol
    fields), merged over every row."""
    if command not in COMMANDS:
        raise InputError(f"command: --paper is for {', '.join(COMMANDS)}, not {command!r}")
    out = {}
    for r in readings():
        for key, value in r.sets.get(command, {}).items():
            if key in out and out[key] != value:
                raise InputError(f"paper_reading: {key!r} set twice for {command}")
            out[key] = value
    return out


def apply(config, command: str, given: set | frozenset = frozenset()):
    """``config`` (a dataclass such as :class:`~vadlab.workflows.study.config.StudyConfig`)
    with the paper's settings for ``command``, except the fields in ``given`` (the options
    the user gave beside ``--paper``, which win; ``protocol.x`` names a protocol field)."""
    changes, protocol = {}, {}
    for key, value in settings(command).items():
        if key in given:
            continue
        if key.startswith("protocol."):
            protocol[key.split(".", 1)[1]] = value
        else:
            changes[key] = tuple(value) if isinstance(value, list) else value
    if protocol:
        changes["protocol"] = replace(config.protocol, **protocol)
    return replace(config, **changes) if changes else config


def unstated(command: str) -> tuple[Reading, ...]:
    """The rows of ``command`` whose value the paper does not state."""
    return tuple(r for r in readings() if command in r.commands and not r.stated)


def _given_by_user(row: Reading, command: str, given) -> bool:
    """True if an option given beside ``--paper`` (its ``dest`` in ``given``) decides this
    row: its own option, or a field the row sets for ``command``."""
    dest = row.option.lstrip("-").replace("-", "_") if row.option.startswith("--") else None
    return dest in given or any(key in given for key in row.sets.get(command, {}))


def unstated_lines(command: str, width: int = 100, given=frozenset()) -> list[str]:
    """The printout of ``--paper``: what the paper does not specify and what was chosen;
    a row decided by an option given beside ``--paper`` (``given``: their ``dest``) says
    so instead of printing the paper reading's value, which this run does not use."""
    rows = unstated(command)
    lines = [f"vadlab {command} --paper: the paper's patient reading, printed gains and "
             f"values, protocol and statistics.",
             f"The paper does not specify {len(rows)} things this run needs; chosen "
             f"(docs/assumptions.md gives each reason and alternative):"]
    for r in rows:
        text = (f"- {r.topic} ({r.option}): as given on the command line (the paper "
                f"reading's choice, not used here: {r.chosen})"
                if _given_by_user(r, command, given) else f"- {r.topic} ({r.option}): {r.chosen}")
        lines.extend(textwrap.wrap(text, width, initial_indent="  ", subsequent_indent="    "))
    return lines


def _cell(text: str) -> str:
    return (text or "").replace("|", "\\|").replace("\n", " ")


def markdown_table() -> str:
    """docs/assumptions.md's table: one row per decision, every command."""
    head = ("| decision | option | the paper | stated | `--paper` runs | default (if "
            "different) | alternatives | reason |")
    lines = [head, "|" + "---|" * 8]
    for r in readings():
        lines.append("| " + " | ".join(_cell(x) for x in (
            r.topic, f"`{r.option}`" if r.option.startswith("--") else r.option, r.paper,
            "yes" if r.stated else "**no**", r.chosen, r.default, r.alternatives,
            r.reason)) + " |")
    return "\n".join(lines) + "\n"


__all__ = ["COMMANDS", "Reading", "apply", "markdown_table", "readings", "settings",
           "unstated", "unstated_lines"]
