"""can_dbc: the CAN matrix of the MR suspension (the DBC file) and its one shared codec.

The DBC file beside this module is the single source of truth for every frame on the bus; it
ships inside the installed distribution as package data and is found through
:func:`dbc_path`, in a checkout and in an installed wheel alike.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cantools.database.can import Database

DBC_NAME = "mr_suspension.dbc"


def dbc_path() -> Path:
    """Path of the project's DBC file (package data of ``can_dbc``)."""
    return Path(str(resources.files(__package__).joinpath(DBC_NAME)))


def load_database(path: str | Path | None = None) -> Database:
    """The matrix as a strict ``cantools`` database (overlapping signals are an error)."""
    import cantools

    db = cantools.database.load_file(str(path or dbc_path()), strict=True)
    if not isinstance(db, cantools.database.can.Database):
        raise ValueError(f"{path or dbc_path()}: not a CAN matrix (a DBC file is expected)")
    return db
