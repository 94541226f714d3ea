"""MkDocs hook: the docstrings' reStructuredText simple tables (``=====  =====`` borders, easy to
read in `help()` and on a terminal) are shown as preformatted blocks instead of being run into
one paragraph by Markdown. Registered as a Markdown extension, so it applies to the pages and to
the docstrings mkdocstrings renders with the same extensions."""

from __future__ import annotations

import re
from typing import Any

from markdown import Extension
from markdown.preprocessors import Preprocessor

BORDER = re.compile(r"^\s*=+(?: +=+)+\s*$")


def fence_rst_tables(lines: list[str]) -> list[str]:
    """Wrap each simple table in a ``text`` fence: from a border line to the border that is
    followed by a blank line or the end (with or without a header rule between).

    >>> fence_rst_tables(["a", "==  ==", "x   y", "==  ==", "1   2", "==  ==", "", "b"])
    ['a', '', '```text', '==  ==', 'x   y', '==  ==', '1   2', '==  ==', '```', '', '', 'b']
    """
    out: list[str] = []
    i = 0
    while i < len(lines):
        if BORDER.match(lines[i]):
            ends = [
                j
                for j in range(i + 1, len(lines))
                if BORDER.match(lines[j]) and (j + 1 == len(lines) or not lines[j + 1].strip())
            ]
            if ends:
                end = ends[0]
                out += ["", "```text", *lines[i : end + 1], "```", ""]
                i = end + 1
                continue
        out.append(lines[i])
        i += 1
    return out


class _RstTables(Preprocessor):
    def run(self, lines: list[str]) -> list[str]:
        return fence_rst_tables(lines)


class RstTablesExtension(Extension):
    def extendMarkdown(self, md: Any) -> None:  # Python-Markdown names it
        # before the fenced-code preprocessor (priority 25) so the new fence is honoured
        md.preprocessors.register(_RstTables(md), "rst_simple_tables", 30)


def on_config(config: Any) -> Any:
    config.markdown_extensions.append(RstTablesExtension())
    return config
