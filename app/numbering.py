"""One way of numbering frames (and clusters) across the app, the command line and the files.

Frames are numbered from 0, as the landmark files store them, as ``--frames START:END`` takes them and as the
video decoder counts them; a cluster is numbered from 0 as the model stores it. On screen an index is shown
with the last one beside it, ``770 / 882``, never with a count ("770 of 883") whose last index is one less.
"""

from __future__ import annotations

#: What the numbering is, for tooltips.
NUMBERING_TIP = "frames are numbered from 0, as in the landmark files and hierface's --frames START:END"


def index_text(index: int, count: int) -> str:
    """``index`` of ``count`` things numbered from 0: ``"770 / 882"``."""
    return f"{int(index)} / {max(int(count) - 1, 0)}"
