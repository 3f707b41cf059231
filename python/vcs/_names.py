"""Names a user gave (joints, cameras, files, topics) made safe for every output vcs writes.

A name is data, not markup, and may hold anything its source allows: a CSV header may read
``$\\foo$``, which matplotlib would parse as mathtext (and fail to); a file name or a header
read with ``surrogateescape`` holds lone surrogates (``"\\udc80"`` for the byte 0x80), which no
encoder writes, so a PNG title, a UTF-8 page or a CSV file holding one cannot be written; a
name starting with ``=`` is a formula to a spreadsheet. Each output passes names through one
of the functions here, at the point where they enter it:

- :func:`encodable`: lone surrogates spelled out, for text encoded as a whole (HTML pages);
- :func:`printable`: also control characters spelled out, so the name stays one line of
  visible text (messages, file headers);
- :func:`plot_text`: also matplotlib's ``$`` escaped, for titles, labels, legends and ticks;
- :func:`spreadsheet_cell`: a printable name a spreadsheet shows as text, never runs.

Every spelling is a backslash escape (``\\x80``, ``\\n``, ``\\udfff``), so a reader sees what
the name held rather than a replacement character that hides it.
"""

from __future__ import annotations

import re

__all__ = ["encodable", "plot_text", "printable", "spreadsheet_cell"]

_SURROGATES = re.compile("[\ud800-\udfff]")
# C0 and C1 controls and DEL: a newline would break a one-line label or a CSV header in two,
# an escape sequence would drive the terminal a message is printed on, and matplotlib's fonts
# have no glyph for any of them (it warns and draws a box).
_UNPRINTABLE = re.compile("[\ud800-\udfff\x00-\x1f\x7f-\x9f]")
#: What a spreadsheet reads as the start of a formula (OWASP's CSV-injection rule); tab and
#: carriage return because some spreadsheets skip them before such a character.
_FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def _escape(match: re.Match[str]) -> str:
    char = match.group()
    code = ord(char)
    if 0xDC80 <= code <= 0xDCFF:
        # What surrogateescape makes of the undecodable byte code - 0xDC00: name the byte.
        return f"\\x{code - 0xDC00:02x}"
    if code >= 0xD800:
        return f"\\u{code:04x}"
    # "\n", "\t", "\x1b": the spelling Python itself uses for them.
    return char.encode("unicode_escape").decode("ascii")


def encodable(text: object) -> str:
    """``text`` with every lone surrogate spelled out as a backslash escape.

    Parameters
    ----------
    text : object
        Converted with ``str``.

    Returns
    -------
    str
        Text that encodes to UTF-8 (or any encoding that holds its other characters);
        otherwise unchanged. An undecodable byte kept by ``surrogateescape`` (``"\\udc80"``)
        reads ``\\x80``, any other lone surrogate ``\\ud800``.
    """
    return _SURROGATES.sub(_escape, str(text))


def printable(text: object) -> str:
    """``text`` as one line of visible, encodable characters: :func:`encodable`, and every
    control character (``\\n``, ``\\t``, ESC, C1 controls, DEL) spelled out as Python spells
    it (``\\n``, ``\\x1b``)."""
    return _UNPRINTABLE.sub(_escape, str(text))


def plot_text(text: object) -> str:
    """``text`` as matplotlib draws it literally: :func:`printable`, every ``$`` escaped.

    Matplotlib reads a string with an even number of unescaped ``$`` as mathtext, whose
    parser fails on ``$\\foo$`` or ``$a_$`` when the figure is drawn; escaped, a string has no
    unescaped ``$`` and is drawn as plain text, where a backslash is just a backslash and
    ``\\$`` reads ``$``. Works for every matplotlib since 2.0 and in every kind of text
    (titles, axis labels, legend entries, tick labels, annotations, colourbar labels), which
    the ``parse_math=False`` of a ``Text`` does not reach. Embedded in a string that also holds
    the caller's own ``$...$`` mathtext, the escaped part still reads as text (mathtext's
    parser unescapes ``\\$`` outside the dollars).

    Notes
    -----
    Meant for matplotlib's own renderer (``text.usetex`` off, its default): a name given to
    LaTeX would need LaTeX's escapes instead.
    """
    return printable(text).replace("$", r"\$")


def spreadsheet_cell(text: object) -> str:
    """``text`` as a header cell a spreadsheet shows as text: :func:`printable` (so the header
    stays one physical line) and, when it starts like a formula (``=``, ``+``, ``-``, ``@``),
    a single quote put before it, as OWASP's CSV-injection rule asks.

    Quote the cell too (the csv module does): this makes it inert, not well-formed.
    """
    cell = printable(text)
    return "'" + cell if cell.startswith(_FORMULA_STARTS) else cell
