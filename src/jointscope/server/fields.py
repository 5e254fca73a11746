"""Checked request values shared by the API's and the dashboard's routes.

Row ids (tests, tokens, alerts) are 32-bit INTEGER columns in both databases: an id beyond
that range is not "not found" to the database but an error of the driver (SQLite's
OverflowError, PostgreSQL's "integer out of range"). Declaring the range makes such a
request a 422 naming the parameter, before it reaches the database.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Path
from pydantic import Field

#: The largest id an INTEGER column holds (SQLite and PostgreSQL alike, as 32-bit).
ROW_ID_MAX = 2**31 - 1

#: A row id in a request body.
RowId = Annotated[int, Field(ge=1, le=ROW_ID_MAX)]
#: A row id in a URL path.
PathId = Annotated[int, Path(ge=1, le=ROW_ID_MAX)]

__all__ = ["ROW_ID_MAX", "PathId", "RowId"]
