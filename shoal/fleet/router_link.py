"""The link between two routers (`shoal run --routers 2`), through a TCP relay that can be cut.

router-2 connects to the router through this relay, run by the launcher on 127.0.0.1, so the
`router_link` fault (shoal/fleet/faults.py) can cut that link alone while both routers and every
client stay up. `cut()` closes every relayed connection at once (each side sees its link close,
as when a host's network goes down and its sockets are reset) and refuses new connections
until `mend()`; then router-2's connect retry opens the link again. A silent cut (packets
dropped, sockets open) would be noticed only after the Zenoh lease (5 s, runtime/transport.py).

Bytes are relayed unchanged (TLS, if any, passes through end to end).
"""

from __future__ import annotations

import socket
import threading

CHUNK = 65536


class LinkRelay:
    """127.0.0.1:`port` -> `target`, one thread per direction of each connection."""

    def __init__(self, target_port: int, host: str = "127.0.0.1") -> None:
        self.target = (host, target_port)
        self.server = socket.socket()
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind((host, 0))
        self.server.listen(8)
        self.port: int = self.server.getsockname()[1]
        self._lock = threading.Lock()
        self._open: list[socket.socket] = []
        self._cut = False
        self._closed = False
        self.connections = 0  # relayed connections opened (router-2's link, each reconnect)
        self.refused = 0  # connections refused while cut
        threading.Thread(target=self._accept, name="router-link", daemon=True).start()

    @property
    def is_cut(self) -> bool:
        return self._cut

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self.server.accept()
            except OSError:
                return  # closed
            with self._lock:
                if self._cut or self._closed:
                    self.refused += 1
                    _drop(conn)
                    continue
            try:
                upstream = socket.create_connection(self.target, timeout=5.0)
            except OSError:
                _drop(conn)
                continue
            upstream.settimeout(None)
            for s in (conn, upstream):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._open += [conn, upstream]
                self.connections += 1
            for a, b in ((conn, upstream), (upstream, conn)):
                threading.Thread(target=self._pump, args=(a, b), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket) -> None:
        try:
            while data := src.recv(CHUNK):
                dst.sendall(data)
        except OSError:
            pass
        for s in (src, dst):  # one side closed: close the pair
            self._forget(s)

    def _forget(self, s: socket.socket) -> None:
        with self._lock:
            if s in self._open:
                self._open.remove(s)
        _drop(s)

    def cut(self) -> None:
        """Close every relayed connection and refuse new ones until `mend`."""
        with self._lock:
            self._cut = True
            sockets, self._open = self._open, []
        for s in sockets:
            _drop(s)

    def mend(self) -> None:
        with self._lock:
            self._cut = False

    def close(self) -> None:
        self._closed = True
        self.cut()
        _drop(self.server)


def _drop(s: socket.socket) -> None:
    try:
        s.shutdown(socket.SHUT_RDWR)  # wakes a thread blocked in recv on it
    except OSError:
        pass
    s.close()
