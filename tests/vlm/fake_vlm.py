"""A real OpenAI-compatible HTTP server on 127.0.0.1 (stdlib only) for the critic tests.

``FakeVLM(responder)`` serves ``POST /v1/chat/completions``. For every request it records the
JSON body, headers and arrival time, decodes the images, and calls ``responder(request)`` which
returns a :class:`Reply` (status, text or error, delay). Checks a test asks for (model, number
and size of images) are done in the server thread; failures go to ``problems`` and get a 400.
"""

from __future__ import annotations

import base64
import io
import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import numpy as np
from PIL import Image


@dataclass
class Reply:
    text: str | None = None
    status: int = 200
    delay_s: float = 0.0
    headers: dict[str, str] = field(default_factory=dict)
    raw: bytes | None = None  # sent as the body as is (status 200), for broken servers


@dataclass
class Received:
    body: dict[str, Any]
    headers: dict[str, str]
    t: float
    images: list[np.ndarray]
    labels: list[str]

    @property
    def prompt(self) -> str:
        """Text of the first user message's first part."""
        return self.body["messages"][0]["content"][0]["text"]

    @property
    def last_text(self) -> str:
        content = self.body["messages"][-1]["content"]
        return content if isinstance(content, str) else content[0]["text"]


H, W = 24, 32


def scene(seed: int, marker: bool = False) -> np.ndarray:
    """A small noisy grey image; ``marker`` plants a red 6x6 square."""
    rng = np.random.default_rng(seed)
    img = rng.integers(60, 180, size=(H, W, 3), dtype=np.uint8)
    img[..., 0] = np.minimum(img[..., 0], 150)  # no stray strong reds
    if marker:
        img[8:14, 10:16] = (255, 0, 0)
    return img


def decode_images(body: dict[str, Any]) -> tuple[list[np.ndarray], list[str]]:
    """Images (in order) and the text label right before each one."""
    images, labels = [], []
    for message in body["messages"]:
        content = message["content"]
        if not isinstance(content, list):
            continue
        last_text = ""
        for part in content:
            if part["type"] == "text":
                last_text = part["text"]
            elif part["type"] == "image_url":
                url = part["image_url"]["url"]
                assert url.startswith("data:image/png;base64,"), url[:40]
                raw = base64.b64decode(url.split(",", 1)[1])
                with Image.open(io.BytesIO(raw)) as img:
                    assert img.format == "PNG"
                    images.append(np.asarray(img.convert("RGB")))
                labels.append(last_text)
    return images, labels


def has_marker(image: np.ndarray) -> bool:
    """A planted red square: at least 16 strongly red pixels."""
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return int(((r > 200) & (g < 60) & (b < 60)).sum()) >= 16


def marker_responder(req: Received) -> Reply:
    """Answers 'Best Result: k' for the (1-based) image carrying the red marker."""
    hits = [i for i, img in enumerate(req.images) if has_marker(img)]
    k = hits[0] + 1 if hits else 1
    return Reply(f"The red object is where the subtask wants it in future result {k}.\nBest Result: {k}")


def completion(text: str | None, model: str, prompt_tokens: int = 100, completion_tokens: int = 20) -> dict:
    return {
        "id": "chatcmpl-fake",
        "object": "chat.completion",
        "created": int(time.time()),
        "model": model,
        "choices": [{"index": 0, "message": {"role": "assistant", "content": text}, "finish_reason": "stop"}],
        "usage": {
            "prompt_tokens": prompt_tokens,
            "completion_tokens": completion_tokens,
            "total_tokens": prompt_tokens + completion_tokens,
        },
    }


class FakeVLM:
    def __init__(
        self,
        responder: Callable[[Received], Reply] = marker_responder,
        *,
        model: str = "fake-vlm",
        n_images: int | None = None,
        image_shape: tuple[int, int, int] | None = None,
    ) -> None:
        self.responder = responder
        self.model = model
        self.n_images = n_images
        self.image_shape = image_shape
        self.received: list[Received] = []
        self.problems: list[str] = []
        self.in_flight = 0
        self.max_in_flight = 0
        self._lock = threading.Lock()
        self._server = ThreadingHTTPServer(("127.0.0.1", 0), self._handler_class())
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True)
        self._thread.start()

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self._server.server_address[1]}/v1"

    def stop(self) -> None:
        self._server.shutdown()
        self._server.server_close()

    def __enter__(self) -> FakeVLM:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _check(self, req: Received) -> list[str]:
        problems = []
        if req.body.get("model") != self.model:
            problems.append(f"model {req.body.get('model')!r} != {self.model!r}")
        if self.n_images is not None and len(req.images) != self.n_images:
            problems.append(f"{len(req.images)} images, expected {self.n_images}")
        if self.image_shape is not None:
            for i, img in enumerate(req.images):
                if img.shape != self.image_shape:
                    problems.append(f"image {i} has shape {img.shape}, expected {self.image_shape}")
        return problems

    def _serve(self, handler: BaseHTTPRequestHandler) -> None:
        if handler.path != "/v1/chat/completions":
            self._send(handler, 404, {"error": {"message": f"no route {handler.path}"}})
            return
        length = int(handler.headers.get("content-length", 0))
        body = json.loads(handler.rfile.read(length))
        images, labels = decode_images(body)
        req = Received(body, dict(handler.headers), time.monotonic(), images, labels)
        with self._lock:
            self.received.append(req)
            self.in_flight += 1
            self.max_in_flight = max(self.max_in_flight, self.in_flight)
        try:
            problems = self._check(req)
            if problems:
                with self._lock:
                    self.problems.extend(problems)
                self._send(handler, 400, {"error": {"message": "; ".join(problems)}})
                return
            reply = self.responder(req)
            if reply.delay_s:
                time.sleep(reply.delay_s)
            if reply.raw is not None:
                self._send_raw(handler, reply.raw)
            elif reply.status == 200:
                self._send(handler, 200, completion(reply.text, self.model), reply.headers)
            else:
                self._send(
                    handler, reply.status, {"error": {"message": reply.text or "fake failure"}}, reply.headers
                )
        finally:
            with self._lock:
                self.in_flight -= 1

    @staticmethod
    def _send_raw(handler: BaseHTTPRequestHandler, data: bytes) -> None:
        handler.send_response(200)
        handler.send_header("content-type", "application/json")
        handler.send_header("content-length", str(len(data)))
        handler.end_headers()
        handler.wfile.write(data)

    @staticmethod
    def _send(
        handler: BaseHTTPRequestHandler, status: int, payload: dict, headers: dict | None = None
    ) -> None:
        data = json.dumps(payload).encode()
        try:
            handler.send_response(status)
            handler.send_header("content-type", "application/json")
            handler.send_header("content-length", str(len(data)))
            for k, v in (headers or {}).items():
                handler.send_header(k, v)
            handler.end_headers()
            handler.wfile.write(data)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the client gave up (timeout test)

    def _handler_class(self) -> type[BaseHTTPRequestHandler]:
        fake = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def do_POST(self) -> None:  # noqa: N802
                fake._serve(self)

            def log_message(self, *args: object) -> None:
                pass

        return Handler


def script(*replies: Reply | str) -> Callable[[Received], Reply]:
    """A responder that plays ``replies`` in order, repeating the last one."""
    items = [r if isinstance(r, Reply) else Reply(r) for r in replies]
    count = {"n": 0}
    lock = threading.Lock()

    def respond(req: Received) -> Reply:
        with lock:
            i = min(count["n"], len(items) - 1)
            count["n"] += 1
        return items[i]

    return respond
