"""API tokens and roles.

A token reads ``jst_<prefix>_<secret>``: the prefix (16 hex digits) is not secret and finds
the token's row; the secret (256 random bits) is checked against the row's argon2id hash of
the whole token, in constant time (argon2-cffi). The database never holds a token, only its
hash; a token is shown once, when it is created.

Roles:

- ``robot``: uploads tests for its own robot id and reads its own jobs, nothing else;
- ``viewer``: reads everything (robots, jobs, tests, status, history, alerts);
- ``engineer``: a viewer who also uploads tests for any robot and sets baselines;
- ``admin``: an engineer who also registers robots and manages tokens.
"""

from __future__ import annotations

import hashlib
import hmac
import re
import secrets
import threading
from collections import OrderedDict
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from argon2 import PasswordHasher
from sqlalchemy import select
from sqlalchemy.orm import Session

from jointscope.errors import ConfigError, StoreError
from jointscope.monitor import service
from jointscope.monitor.store import Store
from jointscope.server.errors import Unauthenticated
from jointscope.server.hashing import SecretHasher
from jointscope.server.schema import TokenRow

ROLES = ("robot", "viewer", "engineer", "admin")
#: Roles allowed to read the fleet's data.
READERS = frozenset({"viewer", "engineer", "admin"})
#: Roles allowed to upload tests (a robot token: for its own robot only).
UPLOADERS = frozenset({"robot", "engineer", "admin"})
ENGINEERS = frozenset({"engineer", "admin"})
ADMINS = frozenset({"admin"})

# OWASP's argon2id minimum (19 MiB, 2 passes): about 20 ms a check. A token carries 256
# random bits, so the hash's cost guards nothing a guess could reach; it is argon2id so that a
# copied table of hashes is of no use either way, and cheap enough to run on every request.
_HASHER = SecretHasher(PasswordHasher(time_cost=2, memory_cost=19456, parallelism=1))
_TOKEN = re.compile(r"jst_([0-9a-f]{16})_([A-Za-z0-9_-]{43})")

# Tokens this process has verified, as (row id, the row's argon2 hash) -> SHA-256 of the
# token: a robot cell or a dashboard presents the same token on every request, and argon2
# (about 20 ms of CPU) would otherwise be a fifth of a fleet service's work per upload. The
# row is still read on every request, so revocation takes effect at once; a wrong token
# never matches (it is argon2-checked as before); a re-hashed row is a new key.
_VERIFIED: OrderedDict[tuple[int, str], bytes] = OrderedDict()
_VERIFIED_MAX = 10_000
_verified_lock = threading.Lock()


def _known(row: TokenRow, token: str) -> bool:
    digest = hashlib.sha256(token.encode()).digest()
    with _verified_lock:
        seen = _VERIFIED.get((row.id, row.hash))
        if seen is not None:
            _VERIFIED.move_to_end((row.id, row.hash))
    if seen is not None and hmac.compare_digest(seen, digest):
        return True
    if not _check(row.hash, token):
        return False
    with _verified_lock:
        _VERIFIED[(row.id, row.hash)] = digest
        while len(_VERIFIED) > _VERIFIED_MAX:
            _VERIFIED.popitem(last=False)
    return True


@dataclass(frozen=True)
class Principal:
    """Who sent a request: the token's id, role and (for a robot token) robot."""

    token_id: int
    role: str
    robot: str | None
    name: str


@dataclass(frozen=True)
class TokenInfo:
    """A token as listed: never the token itself."""

    id: int
    prefix: str
    role: str
    robot: str | None
    name: str
    created_at: datetime
    revoked_at: datetime | None

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "prefix": self.prefix, "role": self.role, "robot": self.robot,
                "name": self.name, "created_at": self.created_at.isoformat(),
                "revoked_at": None if self.revoked_at is None else self.revoked_at.isoformat()}


@dataclass(frozen=True)
class NewToken:
    """A created token: its listing and the token, to hand over once."""

    info: TokenInfo
    token: str = ""

    def __repr__(self) -> str:  # never the secret in a log or a traceback
        return f"NewToken(info={self.info!r}, token='***')"


def _info(row: TokenRow) -> TokenInfo:
    return TokenInfo(row.id, row.prefix, row.role, row.robot_id, row.name,
                     _aware(row.created_at), _aware(row.revoked_at))


def _aware(t: datetime | None) -> datetime | None:
    # SQLite keeps no zone; every time here is stored in UTC.
    if t is None or t.tzinfo is not None:
        return t
    return t.replace(tzinfo=UTC)


def create_token(store: Store, role: str, robot: str | None = None, name: str = "") -> NewToken:
    """Create a token; its secret is in the result only.

    Parameters
    ----------
    role : str
        One of :data:`ROLES`.
    robot : str, optional
        The robot a ``robot`` token uploads for (required for that role, refused for others).
    name : str
        A note for the listing (who or what holds it).

    Raises
    ------
    ConfigError
        Unknown role, or a robot given or missing against the role.
    StoreError
        Unknown robot.
    """
    if role not in ROLES:
        raise ConfigError(f"unknown role {role!r}; roles are {', '.join(ROLES)}")
    if role == "robot" and not robot:
        raise ConfigError("a robot token needs the robot it uploads for: give --robot ID")
    if role != "robot" and robot:
        raise ConfigError(f"--robot is for robot tokens; a {role} token is not tied to a robot")
    if robot:
        service.robot(store, robot)  # StoreError naming the registered robots
    if len(name) > 128:
        raise ConfigError("a token name is at most 128 characters")
    prefix = secrets.token_hex(8)
    token = f"jst_{prefix}_{secrets.token_urlsafe(32)}"
    store.check_schema()
    with Session(store.engine) as s, s.begin():
        row = TokenRow(prefix=prefix, hash=_HASHER.hash(token), role=role, robot_id=robot,
                       name=name, created_at=datetime.now(UTC))
        s.add(row)
        s.flush()
        return NewToken(_info(row), token)


def list_tokens(store: Store) -> list[TokenInfo]:
    """Every token, revoked ones too, oldest first."""
    store.check_schema()
    with Session(store.engine) as s:
        return [_info(r) for r in s.scalars(select(TokenRow).order_by(TokenRow.id))]


def revoke_token(store: Store, token_id: int) -> TokenInfo:
    """Revoke a token (at once: every request checks). StoreError if there is none."""
    store.check_schema()
    with Session(store.engine) as s, s.begin():
        row = s.get(TokenRow, token_id)
        if row is None:
            raise StoreError(f"no token {token_id} (see 'jointscope token list')")
        if row.revoked_at is None:
            row.revoked_at = datetime.now(UTC)
        s.flush()
        return _info(row)


def verify(store: Store, token: str) -> Principal:
    """The principal of a presented token.

    Raises
    ------
    Unauthenticated
        Malformed, unknown or wrong token, or a revoked one. The message never repeats the
        token.
    """
    token = token.strip()
    m = _TOKEN.fullmatch(token)
    if m is None:
        raise Unauthenticated("invalid API token (a token reads jst_<16 hex digits>_<secret>; "
                              "create one with 'jointscope token create')")
    with Session(store.engine) as s:
        row = s.scalars(select(TokenRow).where(TokenRow.prefix == m.group(1))).first()
        if row is None:
            _check(None, token)  # the same time as a wrong secret
            raise Unauthenticated("invalid API token")
        if not _known(row, token):
            raise Unauthenticated("invalid API token")
        if row.revoked_at is not None:
            raise Unauthenticated(f"API token {row.id} was revoked; ask an admin for a new one")
        return Principal(row.id, row.role, row.robot_id, row.name)


def _check(hashed: str | None, token: str) -> bool:
    return _HASHER.check(hashed, token)


__all__ = ["ADMINS", "ENGINEERS", "READERS", "ROLES", "UPLOADERS", "NewToken", "Principal",
           "TokenInfo", "create_token", "list_tokens", "revoke_token", "verify"]
