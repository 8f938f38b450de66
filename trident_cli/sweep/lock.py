"""The lock of a parts folder: one sweep at a time writes there."""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import stat
from pathlib import Path

from trident_cli.app.scenario import ScenarioError

#: The lock file in the parts folder: held (flock) by the one sweep writing there, and holding its PID.
_LOCK_FILE = ".lock"


class PartsLock:
    """The lock of a parts folder: one sweep at a time writes there.

    An flock on ``<parts>/.lock`` (held for the run, released by the kernel if the process dies), the file
    holding the holder's PID for the message of a second sweep, which is refused at once (exit 2)."""

    def __init__(self, parts: Path, source: str) -> None:
        self.path = parts / _LOCK_FILE
        self.source = source
        self.fd: int | None = None

    def acquire(self) -> None:
        import fcntl

        for _ in range(10):
            if self.path.is_dir() and not self.path.is_symlink():
                shutil.rmtree(self.path)
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o644)
            except FileNotFoundError:  # the sweep that held it finished and removed the folder: make it again
                self.path.parent.mkdir(exist_ok=True)
                continue
            except OSError as e:
                if e.errno != errno.ELOOP:
                    raise
                self.path.unlink()  # a symlink put under the lock's name: never followed
                continue
            if not stat.S_ISREG(os.fstat(fd).st_mode):  # a FIFO or device put under the lock's name
                os.close(fd)
                self.path.unlink()
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 64, 0).decode(errors="replace").strip()
                os.close(fd)
                who = f"PID {holder}" if holder.isdigit() else "another process"
                raise ScenarioError(
                    f"{self.source}: another trident sweep ({who}) is running on "
                    f"{self.path.parent} (it holds {self.path}); two sweeps cannot write one --out at "
                    "once: wait for it to finish or stop it, or choose another --out."
                ) from None
            try:  # the holder may have removed the file between our open and our lock: lock the new one
                same = os.fstat(fd).st_ino == os.stat(self.path, follow_symlinks=False).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            try:
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            except OSError:  # a full disk: the lock is not kept (an open descriptor would keep holding it)
                os.close(fd)
                raise
            self.fd = fd
            return
        raise ScenarioError(
            f"{self.source}: cannot lock {self.path}: it keeps changing; is another sweep starting on the same --out?"
        )

    def release(self, remove: bool = True) -> None:
        """Release the lock (removing the file first, while it is still held, unless asked not to)."""
        if self.fd is None:
            return
        if remove:
            with contextlib.suppress(OSError):
                if os.fstat(self.fd).st_ino == os.stat(self.path, follow_symlinks=False).st_ino:
                    self.path.unlink()
        os.close(self.fd)
        self.fd = None
