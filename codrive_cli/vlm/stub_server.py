"""A local OpenAI-compatible chat-completions server with scripted replies, for tests and offline demos.

    with StubVLMServer(["####[[0, 3]]", StubReply(status=429), StubReply(hold=True)]) as stub:
        scenario.vlm: model="openai/stub", api_base=stub.api_base
        ... stub.requests  # every request body received (JSON), in order

Listens on 127.0.0.1 (a free port unless one is given), in a daemon thread. A script is a list (replies in
order; the last one repeats) or a callable `reply(body: dict) -> str | StubReply` that sees each request body.
"""

from __future__ import annotations

import json
import re
import threading
import time
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Callable, Sequence


@dataclass(frozen=True)
class StubReply:
    content: str = ""
    status: int = 200            # non-200: an OpenAI-style error body with this HTTP status
    hold: bool = False           # answer only when the server stops (the client times out first)
    prompt_tokens: int = 100
    completion_tokens: int = 20


Script = Sequence["str | StubReply"] | Callable[[dict], "str | StubReply"]


def text_of(body: dict) -> str:
    """All text parts of all messages of a request body, joined by new lines."""
    parts = []
    for message in body.get("messages", []):
        content = message.get("content")
        if isinstance(content, str):
            parts.append(content)
        elif isinstance(content, list):
            parts.extend(p.get("text", "") for p in content if isinstance(p, dict) and p.get("type") == "text")
    return "\n".join(parts)


def image_urls(body: dict) -> list[str]:
    """The image URLs (data URLs) of all messages of a request body, in order."""
    urls = []
    for message in body.get("messages", []):
        content = message.get("content")
        if isinstance(content, list):
            urls.extend(p["image_url"]["url"] if isinstance(p.get("image_url"), dict) else p.get("image_url")
                        for p in content if isinstance(p, dict) and p.get("type") == "image_url")
    return urls


def last_user_text(body: dict) -> str:
    """The text of the last user message (the current situation; few-shot examples come before it)."""
    users = [m for m in body.get("messages", []) if m.get("role") == "user"]
    return text_of({"messages": users[-1:]})


def reverse_order_reply(body: dict) -> str:
    """A valid answer no rule policy would give: free vehicles by descending id, paired with the waiting
    requests by ascending id. Grouping questions get `####[]`. Lets tests tell the stub's decisions apart."""
    text = last_user_text(body)
    if "collision risk" in text:
        return "No vehicles are close.\n####[]"
    free = sorted((int(v) for v in re.findall(r"^- V(\d+):", text, re.M)), reverse=True)
    waiting = sorted(int(r) for r in re.findall(r"^- R(\d+):", text, re.M))
    pairs = [[v, r] for v, r in zip(free, waiting)]
    return "Pairing in reverse order.\n####" + json.dumps(pairs)


class StubVLMServer:
    def __init__(self, script: Script, port: int = 0):
        self._script = script
        self._next = 0
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self.requests: list[dict] = []       # JSON bodies, in arrival order
        self.headers: list[dict] = []        # matching request headers
        self._server = ThreadingHTTPServer(("127.0.0.1", port), self._handler_class())
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, name="stub-vlm", daemon=True)

    @property
    def api_base(self) -> str:
        host, port = self._server.server_address[:2]
        return f"http://{host}:{port}/v1"

    def __enter__(self) -> "StubVLMServer":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def serve_forever(self) -> None:
        """Serve in the calling thread (instead of `with`), until interrupted."""
        self._server.serve_forever()

    def close(self) -> None:
        self._stopping.set()
        self._server.shutdown()
        self._server.server_close()

    def _reply_for(self, body: dict) -> StubReply:
        with self._lock:
            self.requests.append(body)
            if callable(self._script):
                reply = self._script(body)
            else:
                reply = self._script[min(self._next, len(self._script) - 1)]
                self._next += 1
        return reply if isinstance(reply, StubReply) else StubReply(content=str(reply))

    def _handler_class(self):
        stub = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # keep test output clean
                pass

            def _send(self, status: int, payload: dict) -> None:
                data = json.dumps(payload).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def do_GET(self) -> None:
                self._send(200, {"object": "list", "data": [{"id": "stub", "object": "model"}]})

            def do_POST(self) -> None:
                raw = self.rfile.read(int(self.headers.get("Content-Length", 0)))
                try:
                    body = json.loads(raw or b"{}")
                except json.JSONDecodeError:
                    self._send(400, {"error": {"message": "body is not JSON", "type": "invalid_request_error"}})
                    return
                with stub._lock:
                    stub.headers.append(dict(self.headers))
                reply = stub._reply_for(body)
                if reply.hold:
                    stub._stopping.wait(timeout=60.0)
                    return
                if reply.status != 200:
                    self._send(reply.status, {"error": {"message": reply.content or f"stub error {reply.status}",
                                                        "type": "stub_error", "code": reply.status}})
                    return
                self._send(200, {
                    "id": f"chatcmpl-stub-{len(stub.requests)}", "object": "chat.completion",
                    "created": int(time.time()), "model": body.get("model", "stub"),
                    "choices": [{"index": 0, "finish_reason": "stop",
                                 "message": {"role": "assistant", "content": reply.content}}],
                    "usage": {"prompt_tokens": reply.prompt_tokens, "completion_tokens": reply.completion_tokens,
                              "total_tokens": reply.prompt_tokens + reply.completion_tokens},
                })

        return Handler


if __name__ == "__main__":  # python -m codrive_cli.vlm.stub_server [--port N]: a local model for offline demos
    import argparse

    parser = argparse.ArgumentParser(description="serve reverse_order_reply on 127.0.0.1")
    parser.add_argument("--port", type=int, default=8000)
    server = StubVLMServer(reverse_order_reply, port=parser.parse_args().port)
    print(f"stub VLM at {server.api_base} (model: hosted_vllm/stub, api_key_env: null); Ctrl-C to stop")
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        server.close()
