"""The CAN matrix as Markdown tables for readers (``python -m can_dbc.describe``).

docs/can-matrix.md holds this output between marker lines; a test keeps them in sync.
"""

from __future__ import annotations

import sys
from typing import Any

from cantools.database.can import Database

from . import load_database
from .busload import compute

BEGIN = "<!-- BEGIN GENERATED: python -m can_dbc.describe -->"
END = "<!-- END GENERATED -->"


def _attr(obj: Any, name: str) -> Any:
    a = (obj.dbc.attributes if obj.dbc else {}).get(name)
    return a.value if a is not None else ""


def markdown(db: Database | None = None) -> str:
    db = db or load_database()
    out = [
        BEGIN,
        "",
        "### Messages",
        "",
        "| ID | message | sender | DLC | cycle | E2E data ID | comment |",
        "|---|---|---|---|---|---|---|",
    ]
    for m in sorted(db.messages, key=lambda m: m.frame_id):
        cyc = f"{m.cycle_time} ms" if m.cycle_time else f"event, >= {_attr(m, 'GenMsgDelayTime')} ms apart"
        e2e_id = "none (ISO-TP)" if _attr(m, "MrDiag") else f"0x{int(_attr(m, 'E2EDataId')):04X}"
        out.append(
            f"| 0x{m.frame_id:03X} | {m.name} | {', '.join(m.senders)} | {m.length} | {cyc} | "
            f"{e2e_id} | {m.comment or ''} |"
        )
    out += [
        "",
        "### Signals (all little-endian / Intel)",
        "",
        "| message | signal | bits | signed | scale | range | unit | values / comment |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for m in sorted(db.messages, key=lambda m: m.frame_id):
        for s in m.signals:
            choices = ", ".join(f"{k} {v}" for k, v in sorted(s.choices.items())) if s.choices else ""
            note = choices or (s.comment or "")
            rng = f"{s.minimum:g} .. {s.maximum:g}" if s.minimum is not None else "raw bytes"
            out.append(
                f"| {m.name} | {s.name} | {s.start}..{s.start + s.length - 1} | "
                f"{'yes' if s.is_signed else 'no'} | {s.scale:g} | {rng} | "
                f"{s.unit or ''} | {note} |"
            )
    out += ["", "### Worst-case bus load (`mr-ecu busload`)", "", "```", compute(db).table(), "```", "", END]
    return "\n".join(out) + "\n"


if __name__ == "__main__":  # pragma: no cover
    sys.stdout.write(markdown())
