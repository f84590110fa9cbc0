"""A client for the OpenAI-compatible chat-completions API (hosted models, llama.cpp's server,
Ollama, vLLM): one POST to `{base_url}/chat/completions`, with timeouts, bounded retries with
back-off on 429 and 5xx, and one-line errors for everything a user can get wrong.

The API key is read from the environment variable the user names and sent only in the
Authorization header to the configured endpoint; it never appears in an error, a log or a result.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import httpx

from dog_core.errors import DogError

RETRIES = 2
"""Extra tries after a 429 or 5xx answer (3 tries in all)."""
BACKOFF_S = 0.5
"""Seconds before the first retry, doubled each time (a Retry-After header is honoured up to
`MAX_WAIT_S`)."""
MAX_WAIT_S = 8.0


@dataclass(frozen=True)
class EndpointConfig:
    """Where the model is: base URL, model name and the name of the variable holding the key.
    None for the URL or the model: the environment's `OPENAI_BASE_URL` / `OPENAI_MODEL`."""

    base_url: str | None = None
    model: str | None = None
    api_key_env: str = "OPENAI_API_KEY"
    timeout_s: float = 60.0
    """httpx's timeout: for connecting and for each read from the server."""

    def resolved(self) -> tuple[str, str, str | None]:
        """(base URL, model, key or None), or a one-line error naming what is missing."""
        url = self.base_url or os.environ.get("OPENAI_BASE_URL")
        if not url:
            raise DogError(
                "no language model endpoint configured: pass --base-url (e.g. http://127.0.0.1:8080/v1 for a "
                "local llama.cpp server) or set OPENAI_BASE_URL"
            )
        if not url.startswith(("http://", "https://")):
            raise DogError(f"--base-url must start with http:// or https://, got {url!r}")
        model = self.model or os.environ.get("OPENAI_MODEL")
        if not model:
            raise DogError("no model named: pass --model NAME or set OPENAI_MODEL")
        if self.timeout_s <= 0:
            raise DogError(f"--timeout must be > 0 seconds, got {self.timeout_s:g}")
        return url.rstrip("/"), model, os.environ.get(self.api_key_env) or None


class ChatClient:
    """Chat completions from one endpoint; `complete(messages)` returns the answer's text."""

    def __init__(self, config: EndpointConfig, transport: httpx.BaseTransport | None = None) -> None:
        url, self.model, key = config.resolved()
        self.base_url = shown(url)
        """The endpoint as messages name it (credentials in the URL left out)."""
        self._url = url
        self.config = config
        headers = {"Authorization": f"Bearer {key}"} if key else {}
        self._http = httpx.Client(timeout=config.timeout_s, headers=headers, transport=transport)

    def close(self) -> None:
        self._http.close()

    def complete(self, messages: list[dict], temperature: float = 0.0) -> str:
        url = f"{self._url}/chat/completions"
        body = {"model": self.model, "messages": messages, "temperature": temperature}
        for attempt in range(RETRIES + 1):
            try:
                r = self._http.post(url, json=body)
            except httpx.TimeoutException:
                raise DogError(
                    f"the language model at {self.base_url} gave no answer within {self.config.timeout_s:g} s "
                    "(--timeout)"
                ) from None
            except httpx.ConnectError:
                raise DogError(
                    f"cannot connect to the language model at {self.base_url}: is the server running?"
                ) from None
            except (httpx.HTTPError, httpx.InvalidURL) as e:
                raise DogError(f"the request to {self.base_url} failed: {type(e).__name__}") from None
            if r.status_code in (401, 403):
                raise DogError(
                    f"the language model at {self.base_url} refused the API key (HTTP {r.status_code}): check "
                    f"${self.config.api_key_env}"
                )
            if r.status_code == 429 or r.status_code >= 500:
                if attempt < RETRIES:
                    time.sleep(_wait(r, attempt))
                    continue
                what = "rate limited" if r.status_code == 429 else "server error"
                raise DogError(
                    f"the language model at {self.base_url}: {what} (HTTP {r.status_code}) after {RETRIES + 1} tries"
                )
            if r.status_code != 200:
                raise DogError(f"the language model at {self.base_url} answered HTTP {r.status_code}: {_detail(r)}")
            try:
                return str(r.json()["choices"][0]["message"]["content"] or "")
            except (ValueError, KeyError, IndexError, TypeError):
                raise DogError(f"the answer from {self.base_url} is not a chat completion") from None
        raise AssertionError("unreachable")


def _wait(r: httpx.Response, attempt: int) -> float:
    try:
        after = float(r.headers.get("retry-after", ""))
    except ValueError:
        after = BACKOFF_S * 2**attempt
    if not math.isfinite(after):
        after = BACKOFF_S * 2**attempt
    return min(max(after, 0.0), MAX_WAIT_S)


def shown(url: str) -> str:
    """The URL as errors show it: without any user:password part."""
    head, sep, rest = url.partition("://")
    return head + sep + rest.split("@", 1)[-1] if "@" in rest.split("/", 1)[0] else url


def _detail(r: httpx.Response) -> str:
    """A short reason from an error body, without echoing anything long."""
    try:
        msg = r.json().get("error", {})
        msg = msg.get("message", "") if isinstance(msg, dict) else str(msg)
    except (ValueError, AttributeError):
        msg = r.text
    msg = " ".join(str(msg).split())
    return (msg[:160] + "...") if len(msg) > 160 else (msg or "no detail")
