"""Rerun viewers: the live stream of a run or a sweep (--spawn, --connect, --serve) and --open after a run."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

import typer

from trident_cli.cli import report, signals
from trident_cli.core import errors


def open_viewer(path: Path) -> str | None:
    """Start the Rerun viewer on ``path``; why it cannot open (one line, a warning), or None."""
    import subprocess

    why = no_display()
    if why is not None:
        return f"--open: {why}, so the viewer was not started; open the recording where there is one: rerun {path}"
    try:
        subprocess.Popen([sys.executable, "-m", "rerun", str(path)], start_new_session=True)
    except OSError as e:
        return f"--open: could not start the Rerun viewer ({e}); open the recording with: rerun {path}"
    return None


def no_display() -> str | None:
    """Why no window can open here (Linux and the BSDs: no X11 or Wayland display to reach), or None."""
    import socket

    if not sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")):
        return None
    wayland = os.environ.get("WAYLAND_DISPLAY")
    if wayland:
        runtime = os.environ.get("XDG_RUNTIME_DIR") or f"/run/user/{os.getuid()}"
        sock = Path(wayland) if os.path.isabs(wayland) else Path(runtime) / wayland
        if sock.exists():
            return None
    x11 = os.environ.get("DISPLAY", "")
    host, _, number = x11.rpartition(":")
    number = number.split(".")[0]
    if not x11 and not wayland:
        return "there is no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    if number.isdigit():
        if host in ("", "unix") and Path(f"/tmp/.X11-unix/X{number}").exists():
            return None
        if host not in ("", "unix"):
            try:
                with socket.create_connection((host, 6000 + int(number)), timeout=0.5):
                    return None
            except OSError:
                pass
    shown = "; ".join(f"{k}={_printable(os.environ[k])!r}" for k in ("DISPLAY", "WAYLAND_DISPLAY") if os.environ.get(k))
    return f"no display answers ({shown})"


def live_wanted(live: dict | None) -> bool:
    """Whether a live stream is asked for (and the live options are consistent)."""
    if not live:
        return False
    chosen = [f"--{k}" for k in ("spawn", "connect", "serve") if live.get(k)]
    if len(chosen) > 1:
        raise errors.InvalidInput(f"{' and '.join(chosen)}: choose one of --spawn, --connect and --serve.")
    if live.get("url") is not None and not live.get("connect"):
        raise errors.InvalidInput(
            f"--url {_printable(live['url'])}: the address is for --connect; add --connect (or leave --url out)."
        )
    return bool(chosen)


def open_live(live: dict, name: str, path: Path | None, kind: str = "run"):
    """The live stream (``kind`` "run": a :class:`~trident_cli.viz.live.LiveRecording`, "atlas": a sweep's
    :class:`~trident_cli.viz.live_atlas.LiveAtlas`); an unreachable viewer is a
    :class:`~trident_cli.viz.viewer.LiveError`."""
    from trident_cli.viz import viewer as rv
    from trident_cli.viz.live import LiveRecording
    from trident_cli.viz.live_atlas import LiveAtlas

    if "RUST_LOG" not in os.environ and "rerun_bindings" not in sys.modules:
        # a viewer that goes away is reported once, in the run's warnings; not by Rerun on every flush tick
        os.environ["RUST_LOG"] = "warn,re_sdk::recording_stream=off,re_grpc_client=off"

    stream = (LiveAtlas if kind == "atlas" else LiveRecording)(
        name,
        path,
        connect=(live.get("url") or rv.DEFAULT_URL) if live.get("connect") else None,
        spawn=bool(live.get("spawn")),
        serve=bool(live.get("serve")),
        grpc_port=live.get("grpc_port", 9876),
        web_port=live.get("web_port", 9090),
        on_warning=lambda m: report.err(f"warning: {m}"),
        stop=lambda: signals.state.late > 0,
    )
    if stream.web_url is not None:
        report.err(
            f"web viewer: {stream.web_url} (the {'sweep' if kind == 'atlas' else 'run'} streams to it; it keeps "
            f"serving after the {'sweep' if kind == 'atlas' else 'run'} until Ctrl-C)"
        )
    return stream


def _printable(text: str) -> str:
    """``text`` with its control characters escaped (an environment variable or a URL, shown in a message)."""
    from trident_cli.viz.viewer import printable

    return printable(text)


def cut_short(stream, what: str = "run") -> str | None:
    """What to say when a signal cut the last wait on the viewer short (the run itself was complete), else None."""
    if stream is None or not stream.stopped:
        return None
    return (
        f"{signals.state.what()} while the last data went to the viewer at {stream.url}: streaming stopped there; "
        f"the {what} itself was complete"
    )


def _serve_until_signal(stream) -> None:
    """Keep a served web viewer up after the run, until the next Ctrl-C or SIGTERM."""
    report.err(f"serving the web viewer at {stream.web_url}; press Ctrl-C to stop")
    seen = signals.state.count
    while signals.state.count == seen and stream.serving:
        time.sleep(0.1)


def then_serve(stream, conclude: Callable[[], NoReturn]) -> NoReturn:
    """Report (``conclude`` exits); with --serve, keep serving the web viewer first, until the next signal."""
    try:
        conclude()
    except typer.Exit:
        if stream is not None and stream.serving:
            _serve_until_signal(stream)
        raise
