"""Print the declared field tables that docs/architecture.md shows (Markdown).

    python docs/make_field_tables.py

The device-array tables are gouge_warp.declared.field_table of the declared Field tuples
(Model.FIELDS, State.FIELDS, Contacts.FIELDS, CONTROL_FIELDS); the Model's host tables
(Model.TABLES, rows of model.Table) get a table of their own. Paste the output into
docs/architecture.md when a declaration changes.
"""

from __future__ import annotations

import dataclasses

from gouge_warp.contacts import Contacts
from gouge_warp.declared import field_table
from gouge_warp.model import Model
from gouge_warp.state import CONTROL_FIELDS, State


def cell(text: str) -> str:
    """Text safe inside a Markdown table cell ("|gap|" would split the row)."""
    return text.replace("|", "\\|")


def escaped(fields):
    return tuple(dataclasses.replace(f, doc=cell(f.doc), unit=cell(f.unit)) for f in fields)


def tables_table(tables) -> str:
    """Model.TABLES: the host name (``<name>_np`` on the Model), unit and where it is written."""
    rows = ["| table | unit | run.h5 /model | checkpoint /packing | fingerprint | meaning |",
            "|---|---|---|---|---|---|"]
    rows += [f"| `{t.name}_np` | {cell(t.unit)} | {t.h5 or '-'} | {t.packing or '-'} | {t.fingerprint or '-'} "
             f"| {cell(t.doc)} |" for t in tables]
    return "\n".join(rows)


def main() -> None:
    sections = [
        ("Model.FIELDS (gouge_warp/model.py): static device arrays", field_table(escaped(Model.FIELDS))),
        ("Model.TABLES (gouge_warp/model.py): host tables", tables_table(Model.TABLES)),
        ("State.FIELDS (gouge_warp/state.py)", field_table(escaped(State.FIELDS))),
        ("Contacts.FIELDS (gouge_warp/contacts.py)", field_table(escaped(Contacts.FIELDS))),
        ("CONTROL_FIELDS (gouge_warp/state.py, Control.FIELDS)", field_table(escaped(CONTROL_FIELDS))),
    ]
    for title, table in sections:
        print(f"### {title}\n\n{table}\n")


if __name__ == "__main__":
    main()
