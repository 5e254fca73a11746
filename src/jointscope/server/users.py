"""Dashboard user accounts, sign-in sessions and the lock-out of repeated failed sign-ins.

A user has a name, a role (``viewer``, ``engineer`` or ``admin``: the roles of
:mod:`.auth`, without ``robot``, which is for machines) and the argon2id hash of a password
(argon2-cffi, as the API tokens). A signed-in browser holds a session cookie of 256 random
bits; the database keeps only its SHA-256 (a cookie is high-entropy, so a fast hash guards it
as well as a slow one) and the session's CSRF token, which every form of the session carries
and the server checks.

After :data:`MAX_FAILURES` failed sign-ins under one name, that name is locked for
:data:`LOCKOUT`, whatever the password; the counter is kept per name given, known or not, so a
lock-out does not tell which names exist.
"""

from __future__ import annotations

import hashlib
import hmac
import re
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

from argon2 import PasswordHasher
from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from jointscope.errors import ConfigError, StoreError
from jointscope.monitor.store import Store
from jointscope.server.hashing import SecretHasher
from jointscope.server.schema import LoginFailureRow, SessionRow, UserRow

#: The roles a person can have.
USER_ROLES = ("viewer", "engineer", "admin")
MAX_FAILURES = 5
LOCKOUT = timedelta(minutes=15)
SESSION_LIFETIME = timedelta(hours=12)
MIN_PASSWORD = 10
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._@-]{0,63}")

# argon2-cffi's defaults (RFC 9106 low-memory: 64 MiB, 3 passes): a password may be weak,
# so each guess should cost. About 50-100 ms a sign-in.
_HASHER = SecretHasher(PasswordHasher())


class SignInError(Exception):
    """A refused sign-in; the message is safe to show (it never says which part was wrong)."""


@dataclass(frozen=True)
class UserInfo:
    id: int
    name: str
    role: str
    created_at: datetime

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "name": self.name, "role": self.role,
                "created_at": self.created_at.isoformat()}


@dataclass(frozen=True)
class SignedIn:
    """A session's user and CSRF token."""

    user: UserInfo
    csrf: str


@dataclass(frozen=True)
class NewSession:
    """A created session: the cookie value (shown once) and its CSRF token."""

    cookie: str
    csrf: str
    user: UserInfo
    expires_at: datetime

    def __repr__(self) -> str:  # never the cookie in a log
        return f"NewSession(user={self.user!r}, cookie='***')"


def _aware(t: datetime | None) -> datetime | None:
    if t is None or t.tzinfo is not None:
        return t
    return t.replace(tzinfo=UTC)  # SQLite keeps no zone; every time here is UTC


def _info(row: UserRow) -> UserInfo:
    return UserInfo(row.id, row.name, row.role, _aware(row.created_at))


def _digest(cookie: str) -> str:
    return hashlib.sha256(cookie.encode()).hexdigest()


def check_name(name: str) -> str:
    if not _NAME.fullmatch(name or ""):
        raise ConfigError(f"a user name is 1-64 letters, digits, '.', '_', '@' or '-' "
                          f"(starting with a letter or digit), got {name!r}")
    return name


def check_password(password: str) -> None:
    if len(password) < MIN_PASSWORD:
        raise ConfigError(f"a password has at least {MIN_PASSWORD} characters")
    if len(password) > 1024:
        raise ConfigError("a password has at most 1024 characters")


def add_user(store: Store, name: str, password: str, role: str) -> UserInfo:
    """Create a user. ConfigError for a bad name, role or password; StoreError if the name
    is taken."""
    check_name(name)
    if role not in USER_ROLES:
        raise ConfigError(f"unknown role {role!r}; a user is one of {', '.join(USER_ROLES)}")
    check_password(password)
    store.check_schema()
    with Session(store.engine) as s, s.begin():
        if s.scalars(select(UserRow).where(UserRow.name == name)).first() is not None:
            raise StoreError(f"user {name!r} exists already (remove it first to replace it)")
        row = UserRow(name=name, hash=_HASHER.hash(password), role=role,
                      created_at=datetime.now(UTC))
        s.add(row)
        s.flush()
        return _info(row)


def list_users(store: Store) -> list[UserInfo]:
    store.check_schema()
    with Session(store.engine) as s:
        return [_info(r) for r in s.scalars(select(UserRow).order_by(UserRow.name))]


def remove_user(store: Store, name: str) -> UserInfo:
    """Remove a user and end their sessions, at once. StoreError if there is none."""
    store.check_schema()
    with Session(store.engine) as s, s.begin():
        row = s.scalars(select(UserRow).where(UserRow.name == name)).first()
        if row is None:
            raise StoreError(f"no user {name!r} (see 'jointscope user list')")
        info = _info(row)
        s.execute(delete(SessionRow).where(SessionRow.user_id == row.id))
        s.delete(row)
        return info


def sign_in(store: Store, name: str, password: str, *,
            now: datetime | None = None) -> NewSession:
    """Check a name and password and open a session.

    Raises
    ------
    SignInError
        Wrong name or password, or the name is locked out after too many failures.
    """
    now = now or datetime.now(UTC)
    name = (name or "").strip()[:64]
    with Session(store.engine) as s, s.begin():
        fail = s.get(LoginFailureRow, name)
        if fail is not None and fail.locked_until is not None:
            until = _aware(fail.locked_until)
            if until > now:
                minutes = max(1, round((until - now).total_seconds() / 60))
                raise SignInError(f"too many failed sign-ins: this account is locked for "
                                  f"{minutes} more minute{'s' if minutes != 1 else ''}")
            s.delete(fail)  # the lock-out has passed: count afresh
            s.flush()
            fail = None
        row = s.scalars(select(UserRow).where(UserRow.name == name)).first()
        # An unknown name is checked against a dummy hash: it costs what a bad password does.
        ok = _HASHER.check(row.hash if row is not None else None, password or "")
        if row is None or not ok:
            if fail is None:
                fail = LoginFailureRow(name=name, count=0, last_at=now)
                s.add(fail)
            fail.count += 1
            fail.last_at = now
            if fail.count >= MAX_FAILURES:
                fail.locked_until = now + LOCKOUT
            locked = fail.locked_until is not None
        else:
            if fail is not None:
                s.delete(fail)
            if _HASHER.needs_rehash(row.hash):
                row.hash = _HASHER.hash(password)
            cookie = secrets.token_urlsafe(32)
            csrf = secrets.token_urlsafe(32)
            expires = now + SESSION_LIFETIME
            s.execute(delete(SessionRow).where(SessionRow.expires_at < now))
            s.add(SessionRow(id=_digest(cookie), user_id=row.id, csrf=csrf, created_at=now,
                             expires_at=expires))
            return NewSession(cookie, csrf, _info(row), expires)
    # Committed the failure count; now refuse.
    if locked:
        raise SignInError(f"too many failed sign-ins: this account is locked for "
                          f"{int(LOCKOUT.total_seconds() // 60)} minutes")
    raise SignInError("wrong user name or password")


def session_user(store: Store, cookie: str | None) -> SignedIn | None:
    """The user and CSRF token of a session cookie; None if unknown, expired or removed."""
    if not cookie or len(cookie) > 128:
        return None
    with Session(store.engine) as s:
        sess = s.get(SessionRow, _digest(cookie))
        if sess is None or _aware(sess.expires_at) <= datetime.now(UTC):
            return None
        user = s.get(UserRow, sess.user_id)
        if user is None:
            return None
        return SignedIn(_info(user), sess.csrf)


def sign_out(store: Store, cookie: str | None) -> None:
    """End a session (nothing if there is none)."""
    if not cookie:
        return
    with Session(store.engine) as s, s.begin():
        s.execute(delete(SessionRow).where(SessionRow.id == _digest(cookie)))


def same_token(a: str | None, b: str | None) -> bool:
    """Constant-time comparison of two CSRF tokens (False if either is missing)."""
    if not a or not b:
        return False
    return hmac.compare_digest(a.encode(), b.encode())


__all__ = ["LOCKOUT", "MAX_FAILURES", "USER_ROLES", "NewSession", "SignInError", "SignedIn",
           "UserInfo", "add_user", "list_users", "remove_user", "same_token", "session_user",
           "sign_in", "sign_out"]
