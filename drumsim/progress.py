"""The progress bar: on in a terminal and in a notebook, off in a pipe or when asked.

tqdm draws it (``tqdm.auto``: a widget in a Jupyter kernel when ipywidgets is installed, text
otherwise). drumsim only decides whether to draw one: ``progress=None`` means "when someone is
watching", which is a terminal on stderr or an IPython kernel (Jupyter, VS Code, Colab), whose
stderr is no terminal. ``progress=False`` never draws one, ``True`` always does.
"""
from __future__ import annotations

import sys
from typing import Any


def in_notebook() -> bool:
    """True inside an IPython kernel (the test tqdm.auto makes: its shell module is loaded)."""
    return "ipykernel.zmqshell" in sys.modules


def watched() -> bool:
    """True when a bar would be seen: stderr is a terminal, or this is a notebook kernel."""
    try:
        tty = sys.stderr.isatty()
    except (AttributeError, ValueError):  # stderr replaced or closed
        tty = False
    return tty or in_notebook()


def progress_bar(progress: bool | None, total: float, **kwargs: Any):
    """A ``tqdm.auto.tqdm`` bar of ``total`` (``kwargs`` go to tqdm), or None when ``progress`` is
    False, or None and nobody is watching (:func:`watched`)."""
    if progress is None:
        progress = watched()
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, **kwargs)
