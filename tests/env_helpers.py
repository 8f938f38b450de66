"""What the tests need of this machine: a free loopback port, and whether the headless viewer can render."""

from __future__ import annotations

import ctypes.util
import glob
import os
import socket


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def vulkan_missing() -> str | None:
    """Why the headless Rerun viewer cannot render here (Mesa's software Vulkan is missing), or None."""
    if os.environ.get("VK_ICD_FILENAMES") or os.environ.get("VK_DRIVER_FILES"):
        return None
    if ctypes.util.find_library("vulkan") is None:
        return "the Vulkan loader (libvulkan1) is not installed"
    dirs = ["/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d"]
    if not any(glob.glob(os.path.join(d, "*.json")) for d in dirs):
        return "no Vulkan ICD is installed (e.g. mesa-vulkan-drivers)"
    return None
