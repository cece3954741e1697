"""An HTTP proxy on 127.0.0.1 that forwards to an S3 server (moto) and injects faults.

Each :class:`Fault` names the requests it hits: the n-th requests (1-based, in ``at``) among
those whose method and path match. Kinds:

- ``slowdown``: answer ``503 SlowDown`` (S3's throttling reply) without forwarding;
- ``denied``: answer ``403 AccessDenied`` without forwarding;
- ``reset``: close the connection with a TCP reset, no reply;
- ``reset-body``: forward, send the reply's headers and half its body, then reset;
- ``before``: call ``action()`` and then forward (e.g. replace the object being read).

Every request is logged as (method, path, what was done) in :attr:`FaultProxy.log`.
"""
from __future__ import annotations

import http.client
import socket
import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import urlsplit

ERROR_BODY = ("<?xml version='1.0' encoding='UTF-8'?><Error><Code>{code}</Code><Message>{message}</Message>"
              "<RequestId>fault-proxy</RequestId></Error>")


@dataclass
class Fault:
    kind: str
    method: str | None = None
    path: str | None = None
    """A substring of the request path (with its query)."""
    at: tuple[int, ...] = (1,)
    action: Callable[[], None] | None = None
    seen: int = field(default=0, init=False)

    def matches(self, method: str, path: str) -> bool:
        return (self.method is None or method == self.method) and (self.path is None or self.path in path)


class FaultProxy:
    """Start with :meth:`start`, point the client at :attr:`url`, stop with :meth:`stop`."""

    def __init__(self, upstream: str, faults: list[Fault] | None = None) -> None:
        parts = urlsplit(upstream)
        self.upstream = (parts.hostname, parts.port)
        self.faults = list(faults or [])
        self.log: list[tuple[str, str, str]] = []
        self.lock = threading.Lock()
        proxy = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args):  # quiet
                pass

            def _any(self):
                body = self.rfile.read(int(self.headers.get("Content-Length") or 0))
                if "chunked" in self.headers.get("Transfer-Encoding", ""):
                    body = self._chunked()
                with proxy.lock:
                    kind, action = "forward", None
                    for fault in proxy.faults:
                        if fault.matches(self.command, self.path):
                            fault.seen += 1
                            if fault.seen in fault.at:
                                kind, action = fault.kind, fault.action
                                break
                    proxy.log.append((self.command, self.path, kind))
                if kind == "slowdown":
                    return self._error(503, "SlowDown", "Please reduce your request rate.")
                if kind == "denied":
                    return self._error(403, "AccessDenied", "Access Denied")
                if kind == "reset":
                    return self._reset()
                if action is not None:
                    action()
                self._forward(body, reset_body=kind == "reset-body")

            do_GET = do_PUT = do_POST = do_HEAD = do_DELETE = _any

            def _chunked(self) -> bytes:
                data = b""
                while True:
                    size = int(self.rfile.readline().split(b";")[0], 16)
                    data += self.rfile.read(size)
                    self.rfile.readline()
                    if size == 0:
                        return data

            def _error(self, status: int, code: str, message: str) -> None:
                body = ERROR_BODY.format(code=code, message=message).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/xml")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                if self.command != "HEAD":
                    self.wfile.write(body)

            def _reset(self) -> None:
                self.connection.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
                self.close_connection = True
                self.connection.close()

            def _forward(self, body: bytes, reset_body: bool) -> None:
                conn = http.client.HTTPConnection(*proxy.upstream, timeout=30)
                headers = {k: v for k, v in self.headers.items() if k.lower() != "transfer-encoding"}
                if body or "Content-Length" in self.headers or "chunked" in self.headers.get("Transfer-Encoding", ""):
                    headers["Content-Length"] = str(len(body))
                conn.request(self.command, self.path, body=body, headers=headers)
                reply = conn.getresponse()
                data = reply.read()
                conn.close()
                self.send_response(reply.status)
                for key, value in reply.getheaders():
                    if key.lower() not in ("transfer-encoding", "content-length", "connection", "server", "date"):
                        self.send_header(key, value)
                length = reply.getheader("Content-Length") if self.command == "HEAD" else str(len(data))
                self.send_header("Content-Length", length or "0")
                self.end_headers()
                if self.command == "HEAD":
                    return
                if reset_body:
                    self.wfile.write(data[: len(data) // 2])
                    self.wfile.flush()
                    return self._reset()
                self.wfile.write(data)

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def start(self) -> FaultProxy:
        self.thread.start()
        return self

    def stop(self) -> None:
        self.server.shutdown()
        self.server.server_close()

    def requests(self, method: str, path: str) -> list[str]:
        """What was done with each request of ``method`` whose path holds ``path``."""
        with self.lock:
            return [kind for m, p, kind in self.log if m == method and path in p]
