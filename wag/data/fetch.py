"""HTTP client for Google's Static Maps and Street View Static APIs: throttle, retry, key hygiene.

Standard library only (``urllib``). What it guarantees:

* a token bucket caps the request rate (``rate_per_s``, burst ``burst``);
* HTTP 429 and 5xx answers, dropped connections, time-outs and responses that fail validation
  (a truncated image) are retried with exponential back-off, ``min(max_s, base_s 2^attempt)``
  times a jitter factor in ``[0.5, 1)`` drawn from a seeded ``np.random.Generator``; a
  ``Retry-After`` header lengthens the wait; the clock and ``sleep`` are injectable;
* HTTP 401/403 stops at once with :class:`InvalidKeyError` (an invalid key, an API not enabled
  for it, or billing off); other 4xx answers raise :class:`FetchError` without retrying;
* the API key never appears in an exception message or a log record: every URL goes through
  :func:`redact`, and every error text is scrubbed of the key itself. Nothing here writes a file.

The cache writers (:mod:`wag.data.fetch_tiles`, :mod:`wag.data.fetch_pano`) validate a body
completely before writing it atomically, so a partial response never reaches the cache.
"""

from __future__ import annotations

import http.client
import logging
import os
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

DEFAULT_BASE_URL = "https://maps.googleapis.com"
STATIC_MAPS_PATH = "/maps/api/staticmap"
STREETVIEW_PATH = "/maps/api/streetview"
STREETVIEW_METADATA_PATH = "/maps/api/streetview/metadata"
RETRY_STATUS = frozenset({429, 500, 502, 503, 504})
KEY_STATUS = frozenset({401, 403})
REDACTED = "REDACTED"

log = logging.getLogger("wag.data.fetch")
T = TypeVar("T")


class FetchError(RuntimeError):
    """A request failed for good; the message names what was requested (never the key)."""


class InvalidKeyError(FetchError):
    """The API rejected the key: stop the whole fetch."""


def redact(text: str, key: str | None = None) -> str:
    """Replace the value of every ``key=`` query parameter (and the key itself) by ``REDACTED``."""
    parts = text.split("key=")
    out = parts[0]
    for p in parts[1:]:
        end = min(
            [i for i in (p.find("&"), p.find(" "), p.find("'"), p.find('"')) if i >= 0],
            default=len(p),
        )
        out += "key=" + REDACTED + p[end:]
    if key:
        out = out.replace(key, REDACTED)
        out = out.replace(urllib.parse.quote(key, safe=""), REDACTED)
    return out


def read_key(env_var: str) -> str:
    """The API key from environment variable ``env_var`` (the value is never echoed)."""
    if not env_var or not env_var.replace("_", "").isalnum():
        raise FetchError(
            f"--key-env must name an environment variable (like GOOGLE_MAPS_KEY); got {env_var!r}"
        )
    key = os.environ.get(env_var, "").strip()
    if not key:
        raise FetchError(
            f"environment variable {env_var} is not set or empty; "
            f"export {env_var}=<your Google Maps Platform API key> "
            "(the key is read from the environment only and never written anywhere)"
        )
    return key


class TokenBucket:
    """At most ``burst`` requests at once and ``rate_per_s`` on average.

    ``acquire()`` blocks (through the injected ``sleep``) until a token is available.
    """

    def __init__(
        self,
        rate_per_s: float,
        burst: int = 1,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ):
        if rate_per_s <= 0:
            raise ValueError(f"rate_per_s must be positive; got {rate_per_s}")
        if burst < 1:
            raise ValueError(f"burst must be at least 1; got {burst}")
        self.rate, self.burst, self.clock, self.sleep = float(rate_per_s), int(burst), clock, sleep
        self.tokens = float(burst)
        self.t = clock()

    def acquire(self) -> float:
        """Take one token; returns the seconds waited."""
        now = self.clock()
        self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
        self.t = now
        waited = 0.0
        if self.tokens < 1.0:
            waited = (1.0 - self.tokens) / self.rate
            self.sleep(waited)
            now = self.clock()
            self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
            self.t = now
            self.tokens = max(
                self.tokens, 1.0
            )  # a sleep that returned early (tests) still grants it
        self.tokens -= 1.0
        return waited


@dataclass(frozen=True)
class RetryPolicy:
    """Exponential back-off: attempt ``a`` (0-based) waits
    ``min(max_s, base_s 2^a) * U[0.5, 1)``."""

    max_attempts: int = 8
    base_s: float = 1.0
    max_s: float = 64.0

    def delay(self, attempt: int, rng: np.random.Generator) -> float:
        return min(self.max_s, self.base_s * 2.0**attempt) * float(rng.uniform(0.5, 1.0))


@dataclass
class ApiClient:
    """GET requests against the Google Maps Platform (or a stand-in at ``base_url``).

    Attributes:
        key: the API key (kept in memory only).
        base_url: scheme and host, e.g. ``https://maps.googleapis.com`` or ``http://127.0.0.1:PORT``.
        rate_per_s, burst: token-bucket throttle.
        retry: back-off policy; ``seed`` seeds its jitter.
        timeout_s: socket time-out per request.
        sleep, clock: injectable for tests.
        stats: counters (``requests``, ``retries``, ``ok``, and per failure kind).
    """

    key: str
    base_url: str = DEFAULT_BASE_URL
    rate_per_s: float = 10.0
    burst: int = 1
    retry: RetryPolicy = field(default_factory=RetryPolicy)
    timeout_s: float = 30.0
    seed: int = 0
    sleep: Callable[[float], None] = time.sleep
    clock: Callable[[], float] = time.monotonic
    stats: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.base_url = self.base_url.rstrip("/")
        self.bucket = TokenBucket(self.rate_per_s, self.burst, self.clock, self.sleep)
        self.rng = np.random.default_rng(self.seed)

    def __repr__(self) -> str:  # the dataclass repr would show the key
        return (
            f"ApiClient(base_url={self.base_url!r}, rate_per_s={self.rate_per_s}, key={REDACTED})"
        )

    def url(self, path: str, params: Mapping[str, Any]) -> str:
        return f"{self.base_url}{path}?{urllib.parse.urlencode({**params, 'key': self.key})}"

    def _count(self, what: str) -> None:
        self.stats[what] = self.stats.get(what, 0) + 1

    def get(
        self, path: str, params: Mapping[str, Any], validate: Callable[[bytes], T], what: str
    ) -> tuple[bytes, T]:
        """Fetch ``path?params&key=...`` and return ``(body, validate(body))``.

        ``validate`` raises ``ValueError`` for a body that is not acceptable (truncated image,
        bad JSON): that counts as a transient failure and is retried. ``what`` names the request
        in messages (e.g. ``"tile (3, 4)"``).
        """
        last = ""
        for attempt in range(self.retry.max_attempts):
            self.bucket.acquire()
            self._count("requests")
            retry_after = 0.0
            try:
                body = self._read(path, params)
                value = validate(body)
                self._count("ok")
                return body, value
            except urllib.error.HTTPError as exc:
                last, retry_after = self._http_failure(exc, path, what)
            except ValueError as exc:
                self._count("invalid_body")
                last = f"invalid response ({exc})"
            except (
                http.client.HTTPException,
                OSError,
            ) as exc:  # dropped, reset, truncated, time-out
                self._count("connection")
                last = f"{type(exc).__name__}: {exc}"
            last = redact(last, self.key)
            if attempt + 1 < self.retry.max_attempts:
                self._back_off(attempt, retry_after, what, last)
        raise FetchError(
            f"{what}: gave up after {self.retry.max_attempts} attempts (last: {last}); "
            "rerun the same command later to resume"
        )

    def _read(self, path: str, params: Mapping[str, Any]) -> bytes:
        """The body of one GET of ``path?params&key=...``."""
        req = urllib.request.Request(self.url(path, params), headers={"User-Agent": "wag-fetch/1"})
        with urllib.request.urlopen(req, timeout=self.timeout_s) as resp:
            return resp.read()

    def _http_failure(self, exc: urllib.error.HTTPError, path: str, what: str) -> tuple[str, float]:
        """``(what went wrong, Retry-After seconds)`` of an HTTP error worth retrying; a rejected
        key is :class:`InvalidKeyError` and any other status not retried a :class:`FetchError`."""
        detail = _error_body(exc)
        if exc.code in KEY_STATUS:
            self._count("key_rejected")
            raise InvalidKeyError(
                redact(
                    f"{what}: the API rejected the key (HTTP {exc.code}{detail}); "
                    "check that the key is valid, "
                    "that the API is enabled for it and billing is on, "
                    "then rerun the same command",
                    self.key,
                )
            ) from None
        if exc.code not in RETRY_STATUS:
            self._count(f"http_{exc.code}")
            raise FetchError(
                redact(
                    f"{what}: HTTP {exc.code}{detail} from {self.base_url}{path}; "
                    "check the request parameters",
                    self.key,
                )
            ) from None
        self._count(f"http_{exc.code}")
        retry_after = _retry_after(exc.headers.get("Retry-After") if exc.headers else None)
        return f"HTTP {exc.code}", retry_after

    def _back_off(self, attempt: int, retry_after: float, what: str, last: str) -> None:
        """Sleep before retry ``attempt + 1``: the policy's jittered delay, at least
        ``retry_after``."""
        wait = max(self.retry.delay(attempt, self.rng), retry_after)
        self._count("retries")
        log.info("%s: %s; retry %d in %.2f s", what, last, attempt + 1, wait)
        self.sleep(wait)


def _error_body(exc: urllib.error.HTTPError) -> str:
    try:
        text = exc.read(300).decode("utf-8", "replace").strip()
    except Exception:  # noqa: BLE001 - the body is only decoration for the message
        return ""
    finally:
        exc.close()
    return f": {' '.join(text.split())[:200]}" if text else ""


def _retry_after(value: str | None) -> float:
    try:
        return max(0.0, float(value)) if value else 0.0
    except ValueError:
        return 0.0
