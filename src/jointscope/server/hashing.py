"""argon2id hashes of the service's secrets: API tokens and dashboard passwords.

One :class:`SecretHasher` per kind of secret, each with its own cost: a password may be weak,
so each guess should cost (argon2-cffi's defaults, RFC 9106 low-memory: 64 MiB, 3 passes);
a token carries 256 random bits, so its hash need only make a copied table useless (OWASP's
minimum: 19 MiB, 2 passes — about 20 ms a check, cheap enough for every request).
"""

from __future__ import annotations

import secrets

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError


class SecretHasher:
    """Hash and check one kind of secret in constant time (argon2-cffi).

    Parameters
    ----------
    hasher : argon2.PasswordHasher
        With the cost for this kind of secret.
    """

    def __init__(self, hasher: PasswordHasher) -> None:
        self._hasher = hasher
        # Checked when no row has the name or prefix given, so that an unknown one costs
        # the same time as a wrong secret.
        self._dummy = hasher.hash(secrets.token_urlsafe(32))

    def hash(self, secret: str) -> str:
        """The argon2id hash to store (never the secret)."""
        return self._hasher.hash(secret)

    def check(self, hashed: str | None, secret: str) -> bool:
        """Whether ``secret`` matches ``hashed``; None (no such row) is checked against a
        dummy hash and is always False."""
        try:
            ok = self._hasher.verify(hashed if hashed is not None else self._dummy, secret)
        except (VerificationError, InvalidHashError):
            return False
        return ok and hashed is not None

    def needs_rehash(self, hashed: str) -> bool:
        """Whether a stored hash has other parameters than this hasher's (rehash it at the
        next successful check)."""
        return self._hasher.check_needs_rehash(hashed)


__all__ = ["SecretHasher"]
