"""MkDocs hooks of the documentation site (``mkdocs.yml``: ``hooks``).

The package's docstrings cross-reference in Sphinx's roles (``:class:`~gcf_mesh.errors.X```,
``:meth:`table```), which mkdocstrings leaves as text: each becomes the code it names, the
``~`` form shortened to its last part as Sphinx shows it.
"""

from __future__ import annotations

import re
from typing import Any

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|mod|data|exc|obj):<code>(~?)([^<]*)</code>")


def _code(match: re.Match[str]) -> str:
    short, target = match.group(1), match.group(2)
    return f"<code>{target.rsplit('.', 1)[-1] if short else target}</code>"


def on_page_content(html: str, **_: Any) -> str:
    return _ROLE.sub(_code, html)
