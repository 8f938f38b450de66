"""What the tests need of this machine: a free loopback port, whether the headless viewer can render, and
how to wait for an event without making the machine's speed part of the test."""

from __future__ import annotations

import ctypes.util
import glob
import os
import socket
import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

#: Seconds after which a wait for an event is called a hang.  Not a speed requirement: a correct run on the
#: slowest, busiest machine (a cold numba compile of every kernel included) finishes far sooner; only a run
#: that never gets there (a deadlock, a lost event) reaches it, and then it fails instead of stalling the suite.
HANG_GUARD = 900.0


def wait_for(what: str, event: Callable[[], T], poll: float = 0.02) -> T:
    """Wait until ``event()`` returns something truthy, and return it; fail after :data:`HANG_GUARD` seconds
    (``what`` names the event in that message)."""
    end = time.monotonic() + HANG_GUARD
    while True:
        got = event()
        if got:
            return got
        if time.monotonic() > end:
            raise AssertionError(
                f"{what}: still not after {HANG_GUARD:.0f} s, a hang (this is a hang guard, not a time limit)"
            )
        time.sleep(poll)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def vulkan_missing() -> str | None:
    """Why the headless Rerun viewer cannot render here (Mesa's software Vulkan is missing), or None."""
    if os.environ.get("VK_ICD_FILENAMES") or os.environ.get("VK_DRIVER_FILES"):
        return None
    fix = "install Mesa's software Vulkan, e.g. `apt-get install mesa-vulkan-drivers libvulkan1`"
    if ctypes.util.find_library("vulkan") is None:
        return f"the Vulkan loader (libvulkan1) is not installed: {fix}"
    dirs = ["/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d"]
    if not any(glob.glob(os.path.join(d, "*.json")) for d in dirs):
        return f"no Vulkan driver (ICD) is installed: {fix}"
    return None


def headless_viewer_missing() -> str | None:
    """Why the headless viewer tests cannot run here (only a missing Vulkan driver: genuinely optional, a skip
    that says what to install), or None.  The viewer executable itself comes with rerun-sdk, a hard
    dependency: without it the install is broken, and the test fails."""
    from trident_cli.viz.viewer import viewer_executable

    if viewer_executable() is None:
        raise AssertionError(
            "the Rerun viewer executable `rerun` (part of rerun-sdk) is found neither next to this "
            "Python nor on PATH: the install is broken, reinstall rerun-sdk"
        )
    return vulkan_missing()


class PatientViewer:
    """A :class:`rerun.experimental.ViewerClient` whose read-only questions (state, schema, screenshot) are
    asked again when the viewer does not answer within Rerun's own fixed deadline, as a software-rendered
    viewer on a busy machine may not: a slow answer is no failure (only :data:`HANG_GUARD` is).  Everything
    else goes to the client as it is."""

    PATIENT = ("get_state", "get_recording_schema", "take_screenshot")

    def __init__(self, client) -> None:
        self._client = client

    def __getattr__(self, name: str):
        attr = getattr(self._client, name)
        if name not in self.PATIENT:
            return attr

        def patient(*args, **kw):
            def once():
                try:
                    return (attr(*args, **kw),)
                except TimeoutError:  # Rerun's deadline for a viewer-control answer passed: ask again
                    return None

            return wait_for(f"the viewer's answer to {name}", once)[0]

        return patient
