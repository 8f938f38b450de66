"""A Rerun viewer to stream to: its address, the check that it answers, starting or serving one, and
bounded waits on it.

A viewer is a gRPC server (HTTP/2).  ``--connect`` must answer as one before anything runs
(:func:`handshake`), so that a socket which only accepts is not taken for a viewer; ``--spawn`` starts the
``rerun`` executable that comes with rerun-sdk (or uses a viewer already listening on its port);
``--serve`` hosts a gRPC server and a web viewer here.  Every wait on a viewer is bounded (:func:`bounded`):
Rerun's blocking calls can wait for ever in native code, where no signal reaches Python.
"""

from __future__ import annotations

import time
from pathlib import Path

from trident_cli.core.errors import InvalidInput

__all__ = [
    "DEFAULT_URL",
    "LIVE_CLOSE_S",
    "LIVE_FLUSH_S",
    "LiveError",
    "abandoned",
    "bounded",
    "check_connect",
    "grpc_address",
    "handshake",
    "printable",
    "reachable",
    "serve_viewer",
    "spawn_viewer",
    "viewer_executable",
]

#: Rerun's local gRPC address (what a viewer started with `rerun` listens on).
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"


class LiveError(InvalidInput):
    """A viewer cannot be reached, started or served (before anything ran): bad input, exit 2 at the CLI."""


def viewer_executable() -> str | None:
    """The ``rerun`` viewer that comes with rerun-sdk: next to the running Python, else on PATH."""
    import shutil
    import sys

    for name in ("rerun", "rerun.exe"):
        sibling = Path(sys.executable).with_name(name)
        if sibling.exists():
            return str(sibling)
    return shutil.which("rerun")


def printable(text: str) -> str:
    """``text`` with its control characters (newlines, tabs, escapes, ...) written as escapes: one line, always."""
    import unicodedata

    return "".join(
        c if unicodedata.category(c)[0] != "C" else c.encode("unicode_escape").decode("ascii") for c in str(text)
    )


def grpc_address(url: str) -> tuple[str, int]:
    """(host, port) of a ``rerun://``, ``rerun+http://`` or ``rerun+https://`` URL ending in ``/proxy``."""
    from urllib.parse import urlsplit

    if printable(url) != url:  # (urlsplit would drop a newline or a tab silently; Rerun would not)
        raise LiveError(
            f"--url {printable(url)}: the address holds a control character (shown escaped); give "
            f"one like {DEFAULT_URL}."
        )
    try:
        u = urlsplit(url)
        port = u.port
    except ValueError as e:
        raise LiveError(f"--url {url}: not a Rerun address ({e}); give e.g. {DEFAULT_URL}.") from None
    if u.scheme not in ("rerun", "rerun+http", "rerun+https") or not u.hostname or u.path.rstrip("/") != "/proxy":
        raise LiveError(
            f"--url {url}: not a Rerun viewer address; give one of the form {DEFAULT_URL} "
            "(scheme rerun://, rerun+http:// or rerun+https://, path /proxy)."
        )
    return u.hostname, port or (443 if u.scheme == "rerun+https" else 9876 if u.scheme == "rerun" else 80)


def reachable(host: str, port: int, timeout: float) -> str | None:
    """None if something accepts a TCP connection at host:port, else the reason."""
    import socket

    try:
        with socket.create_connection((host, port), timeout=timeout):
            return None
    except OSError as e:
        return e.strerror or str(e) or type(e).__name__


#: HTTP/2's connection preface and an empty SETTINGS frame: how a gRPC client (Rerun's SDK) opens a connection.
_H2_HELLO = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def handshake(host: str, port: int, timeout: float, tls: bool = False) -> str | None:
    """None if a gRPC server (what a Rerun viewer is: gRPC over HTTP/2) answers at host:port, else the reason.

    A server of HTTP/2 must answer the client's preface with its own SETTINGS frame first (RFC 9113,
    Sec. 3.4); an HTTP/1 server, a socket that closes, sends anything else or stays silent for ``timeout``
    seconds is not a viewer, whatever accepts the TCP connection."""
    import socket

    deadline = time.monotonic() + timeout
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except OSError as e:
        return e.strerror or str(e) or type(e).__name__
    try:
        if tls:
            import ssl

            ctx = ssl.create_default_context()
            ctx.set_alpn_protocols(["h2"])
            sock = ctx.wrap_socket(sock, server_hostname=host)
        sock.sendall(_H2_HELLO)
        got = b""
        while len(got) < 9:
            sock.settimeout(max(deadline - time.monotonic(), 0.001))
            part = sock.recv(9 - len(got))
            if not part:
                return (
                    "something accepts connections there but closed this one without answering"
                    if not got
                    else f"something there answered {printable(got.decode('latin-1'))!r} and closed the connection"
                )
            got += part
    except TimeoutError:
        return f"something accepts connections there but sent nothing within {timeout:g} s"
    except OSError as e:
        return f"the connection failed: {e.strerror or e}"
    finally:
        sock.close()
    if got[3] != 0x04 or got[4] & 0x1 or got[5:9] != bytes(4):  # type SETTINGS, not an ACK, on stream 0
        hint = " (an HTTP/1 server?)" if got.startswith(b"HTTP/") else ""
        return (
            f"what answers there does not speak gRPC (HTTP/2){hint}: its first bytes were "
            f"{printable(got.decode('latin-1'))!r}"
        )
    return None


#: Streams whose closing was given up (still blocked inside Rerun; see :func:`abandoned`).
_ABANDONED: list = []
#: The longest wait for a viewer to take the last data, and then to close its connection (seconds).
LIVE_FLUSH_S = 5.0
LIVE_CLOSE_S = 3.0


def abandoned() -> int:
    """How many viewer streams could not be closed within their bound (their Rerun threads still block).

    A process with such a stream must end with ``os._exit`` once it has said what it has to say: Rerun's own
    exit handler would wait on the stream for ever."""
    return len(_ABANDONED)


def bounded(call, seconds: float, stop=None) -> str | None:
    """Run ``call()`` in a daemon thread, waiting at most ``seconds`` (less if ``stop()`` becomes true): None
    if it returned, else why not ("timeout", "stopped" or its error).  Rerun's blocking calls release the GIL,
    so the main thread waits here in short steps and a signal's handler runs at once; a call given up keeps
    its stream alive in :data:`_ABANDONED` and Rerun's exit handler is unregistered (it would wait for it)."""
    import threading

    box: dict = {}

    def run() -> None:
        try:
            call()
        except Exception as e:  # noqa: BLE001 - reported to the caller
            box["error"] = e

    th = threading.Thread(target=run, name="trident-rerun-wait", daemon=True)
    th.start()
    deadline = time.monotonic() + seconds
    why = "timeout"
    try:
        while th.is_alive():
            th.join(0.02)
            if stop is not None and stop():
                why = "stopped"
                break
            if time.monotonic() >= deadline:
                break
    finally:
        if th.is_alive():
            import rerun as rr

            _ABANDONED.append(call)
            rr.unregister_shutdown()
    if th.is_alive():
        return why
    return None if "error" not in box else (str(box["error"]) or type(box["error"]).__name__)


def check_connect(url: str, probe_timeout: float) -> tuple[str, int]:
    """(host, port) of the viewer at ``url`` (``--connect``), which must answer as a gRPC server."""
    address = grpc_address(url)
    why = handshake(*address, probe_timeout, tls=url.startswith("rerun+https:"))
    if why is not None:
        raise LiveError(
            f"--connect: no Rerun viewer answers at {url} ({why}). Start one first "
            f"(`rerun` listens on {DEFAULT_URL}), give its address with --url, or use --spawn "
            "to start one, or --serve for a web viewer. Nothing was run."
        )
    return address


def spawn_viewer(name: str, recording_id: str, grpc_port: int, probe_timeout: float) -> tuple[str, tuple[str, int]]:
    """(url, (host, port)) of a viewer on ``grpc_port`` here (``--spawn``): the one that listens there already,
    else one started now (detached: it outlives the run), which must then answer as a gRPC server."""
    import rerun as rr

    exe = viewer_executable()
    if exe is None:
        raise LiveError(
            "--spawn: the Rerun viewer executable `rerun` (part of rerun-sdk) was found neither "
            "next to this Python nor on PATH; reinstall rerun-sdk, or start a viewer yourself "
            "and use --connect. Nothing was run."
        )
    url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    address = ("127.0.0.1", grpc_port)
    if reachable(*address, 0.5) is None:  # something listens there: use it if it is a viewer
        why = handshake(*address, probe_timeout)
        if why is not None:
            raise LiveError(
                f"--spawn: port {grpc_port} is taken, and not by a Rerun viewer ({why}); stop "
                "what listens there or choose another --grpc-port. Nothing was run."
            )
        return url, address
    try:
        # (spawn() reads whether logging is enabled from a recording: give it one, not the global)
        rr.spawn(
            port=grpc_port,
            connect=False,
            executable_path=exe,
            detach_process=True,
            recording=rr.RecordingStream(name, recording_id=recording_id),
        )
    except Exception as e:  # noqa: BLE001 - whatever the spawn says, one paragraph for the user
        raise LiveError(f"--spawn: could not start the Rerun viewer {exe} ({e}). Nothing was run.") from None
    why = reachable(*address, probe_timeout) or handshake(*address, probe_timeout)
    if why is not None:
        raise LiveError(
            f"--spawn: the Rerun viewer {exe} did not start listening on {url} ({why}): "
            "is there no display (DISPLAY, WAYLAND_DISPLAY) or no graphics driver? On a machine "
            "without a display use --serve and open its URL elsewhere. Nothing was run."
        )
    return url, address


def serve_viewer(stream, grpc_port: int, web_port: int) -> tuple[str, str]:
    """(gRPC url, web viewer url) of a gRPC server and a web viewer hosted here for ``stream`` (``--serve``);
    both ports must be free."""
    import rerun as rr

    for port, what in ((grpc_port, "gRPC"), (web_port, "web viewer")):
        if reachable("127.0.0.1", port, 0.3) is None:
            raise LiveError(
                f"--serve: port {port} (for the {what}) is already in use; stop what "
                "listens there or choose other ports (--grpc-port, --web-port). "
                "Nothing was run."
            )
    url = stream.serve_grpc(grpc_port=grpc_port)
    rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=url)
    from urllib.parse import quote

    return url, f"http://127.0.0.1:{web_port}/?url={quote(url, safe='')}"
