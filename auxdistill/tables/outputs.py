"""The files auxdistill-tables writes, staged and then put in place together: a table or figure
folder that cannot be written stops the command with one line naming the path, before any table
is replaced (no half-updated set of tables), and leaves no temp file behind."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Dict, List


class OutputError(OSError):
    """An output could not be written or removed; the message names the path and why."""


def _error(path: Path, exc: OSError, what: str = "write") -> OutputError:
    return OutputError(f"cannot {what} {path}: {exc.strerror or type(exc).__name__}")


def _remove(path: Path) -> None:
    try:
        path.unlink(missing_ok=True)
    except OSError:  # its folder is not there or not a folder: nothing was left behind
        pass


class Outputs:
    def __init__(self):
        self.texts: Dict[Path, str] = {}
        self.staged: Dict[Path, Path] = {}  # target -> drawn temp file beside it
        self.stale: List[Path] = []

    def text(self, path: Path, text: str) -> None:
        self.texts[Path(path)] = text

    def figure(self, path: Path, draw: Callable[[Path], bool]) -> bool:
        """Draws into a temp file beside path (draw returns False for nothing to draw)."""
        path = Path(path)
        tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            drawn = draw(tmp)
        except OSError as exc:
            self._discard()
            _remove(tmp)
            raise _error(path.parent if not path.parent.is_dir() else path, exc) from None
        if drawn:
            self.staged[path] = tmp
        return drawn

    def remove_stale(self, paths: List[Path]) -> List[Path]:
        """Marks the existing ones of paths for removal at commit; returns them."""
        found = [Path(p) for p in paths if Path(p).is_file()]
        self.stale += found
        return found

    def commit(self) -> List[Path]:
        """Puts every output in place (texts only where they changed), removes the stale files;
        returns the written paths in order."""
        for folder in sorted({p.parent for p in [*self.texts, *self.staged]}):
            try:
                folder.mkdir(parents=True, exist_ok=True)
                if not os.access(folder, os.W_OK):
                    raise PermissionError(13, "Permission denied")
            except OSError as exc:
                self._discard()
                raise _error(folder, exc) from None
        written: List[Path] = []
        try:
            for path, text in self.texts.items():
                if not path.is_file() or path.read_text(encoding="utf-8") != text:
                    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
                    try:
                        tmp.write_text(text, encoding="utf-8")
                        os.replace(tmp, path)
                    finally:
                        _remove(tmp)
                written.append(path)
            for path, tmp in list(self.staged.items()):
                os.replace(tmp, path)
                del self.staged[path]
                written.append(path)
        except OSError as exc:
            self._discard()
            raise _error(path, exc) from None
        for path in self.stale:
            try:
                path.unlink(missing_ok=True)
            except OSError as exc:
                raise _error(path, exc, "remove the stale") from None
        return written

    def _discard(self) -> None:
        for tmp in self.staged.values():
            _remove(tmp)
        self.staged.clear()
