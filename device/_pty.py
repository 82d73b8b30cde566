"""Raw pseudo-terminals for the software band and the fault relay."""

from __future__ import annotations

import errno
import os
import select
import tty
from pathlib import Path

__all__ = ["Pty"]


class Pty:
    """A raw pseudo-terminal whose master side this process serves.

    Clients open :attr:`path` (or the optional symlink) like a serial port. The slave side is
    kept open here too, so a client closing it does not turn the master into EIO; a client
    opening it later gets its input flushed by pyserial.

    Arguments:
        link: optional path of a symlink to the slave, replaced atomically, so that a client can
            reopen the "same port" after this pty was closed and a new one made (a USB replug).
    """

    def __init__(self, link: str | os.PathLike[str] | None = None) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no CR/LF mangling, 0x00 passes through
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self._slave)
        self.link = Path(link) if link is not None else None
        if self.link is not None:
            tmp = self.link.with_name(f".{self.link.name}.{os.getpid()}.lnk")
            tmp.unlink(missing_ok=True)
            os.symlink(self.path, tmp)
            os.replace(tmp, self.link)
        self.closed = False

    @property
    def name(self) -> str:
        """The path a client should open: the symlink when there is one."""
        return str(self.link) if self.link is not None else self.path

    def fileno(self) -> int:
        """The master descriptor (for select)."""
        return self.master

    def read(self, timeout: float) -> bytes:
        """Returns what the client wrote, waiting up to ``timeout`` s; ``b""`` when nothing."""
        ready, _, _ = select.select([self.master], [], [], max(timeout, 0.0))
        if not ready:
            return b""
        try:
            return os.read(self.master, 4096)
        except BlockingIOError:
            return b""
        except OSError as exc:
            if exc.errno == errno.EIO:  # no client at the moment
                return b""
            raise

    def write(self, data: bytes) -> None:
        """Sends bytes to the client; dropped when nobody reads (as a UART with no listener)."""
        view = memoryview(data)
        while view:
            try:
                view = view[os.write(self.master, view) :]
            except BlockingIOError:
                return
            except OSError as exc:
                if exc.errno == errno.EIO:
                    return
                raise

    def close(self) -> None:
        """Closes both sides and removes the symlink if it still points here."""
        if self.closed:
            return
        self.closed = True
        if self.link is not None:
            try:
                if os.readlink(self.link) == self.path:
                    self.link.unlink()
            except OSError:
                pass
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> Pty:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
