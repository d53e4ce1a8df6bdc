"""mkdocs hook: the package's docstrings are numpydoc with reStructuredText roles
(``:class:`~a.b.C```, ``:func:`f```) and paragraphs ending in ``::``; mkdocstrings renders them
as Markdown, so the roles would show literally.  Rendered as code (the ``~`` form by its last
name, as Sphinx shows it) and the ``::`` as a colon."""

import re

ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|obj|exc):<code>(~?)([^<]+)</code>")


def _name(m: re.Match) -> str:
    target = m.group(2)
    return f"<code>{target.rsplit('.', 1)[-1] if m.group(1) else target}</code>"


def on_page_content(html, page, config, files):
    html = ROLE.sub(_name, html)
    return re.sub(r"::(\s*</p>)", r":\1", html)
