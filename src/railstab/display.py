"""How results show themselves in a shell and a notebook: short reprs, HTML tables, DataFrames.

Every result object of railstab has a one-line ``repr`` (the model, the numbers that matter),
a ``_repr_html_`` for notebooks (a caption and a table) and, where it holds rows,
``to_frame()`` (pandas, imported only then; refused with the install command where pandas is
missing).  This module holds the pieces they share.
"""

from __future__ import annotations

import html

from .errors import RequestError

__all__ = ["html_table", "frame", "model_title"]

#: The most rows a notebook table shows before it says how many more there are.
MAX_ROWS = 40


def model_title(model) -> str:
    """The model's name, with its variant."""
    name = getattr(model, "name", "") or str(model)
    variant = getattr(model, "variant", None)
    return f"{name} [{variant}]" if variant else name


def html_table(caption: str, head, rows) -> str:
    """A small HTML table for ``_repr_html_``: the caption in bold, at most :data:`MAX_ROWS` rows."""
    rows = list(rows)
    out = [f"<div><b>{html.escape(caption)}</b><table><thead><tr>"]
    out += [f"<th>{html.escape(str(h))}</th>" for h in head]
    out.append("</tr></thead><tbody>")
    for r in rows[:MAX_ROWS]:
        out.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>")
    out.append("</tbody></table>")
    if len(rows) > MAX_ROWS:
        out.append(f"<i>… {len(rows) - MAX_ROWS} more rows (.to_frame() has them all)</i>")
    out.append("</div>")
    return "".join(out)


def frame(records, columns=None):
    """A pandas DataFrame of ``records`` (a list of dicts).

    Raises
    ------
    RequestError
        When pandas is not installed.
    """
    try:
        import pandas as pd
    except ImportError:
        raise RequestError("to_frame() needs pandas: pip install pandas") from None
    return pd.DataFrame.from_records(list(records), columns=columns)
