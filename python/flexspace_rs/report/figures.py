"""What every report figure shares: matplotlib (imported lazily, Agg backend),
the atomic PNG write, and the loop that writes a list of figures."""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from ..scenario import default_file_mode


@dataclass(frozen=True)
class Figure:
    """A written figure: its file name and what it shows."""

    name: str
    title: str


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (imported on first use only)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig: Any, path: str) -> None:
    """Write fig to path as PNG through a temporary file in the same folder (no half file)."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".png", dir=folder)
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", dpi=110)
        os.chmod(tmp, default_file_mode())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_pngs(plt: Any, out_dir: str, makers: Sequence[tuple[str, str, Callable[[], Any]]]) -> list[Figure]:
    """Make and write each (file name, title, maker) into out_dir, closing each
    figure; returns what was written."""
    written = []
    for name, title, make in makers:
        fig = make()
        try:
            save_png(fig, os.path.join(out_dir, name))
        finally:
            plt.close(fig)
        written.append(Figure(name, title))
    return written
