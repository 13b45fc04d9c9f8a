"""The one exception type for mistakes a user can make.

The CLI turns a :class:`UserError` into one line on stderr and exit code 1; anything
else is a bug and keeps its traceback.
"""

import reprlib


class UserError(Exception):
    """A bad file, layout, argument or device: say what and where, in one line."""


#: How much of a file's content an error message may quote: enough to recognise it, never a
#: flood (a 1 KB YAML of aliases can expand to hundreds of megabytes of value).
QUOTE_CHARS = 200


class _Short(reprlib.Repr):
    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() > 600:  # Python refuses to print integers of more than 4300 digits
            return f"<an integer of about {int(x.bit_length() * 0.30103)} digits>"
        return super().repr_int(x, level)


def quote(value: object, limit: int = QUOTE_CHARS) -> str:
    """``repr(value)`` cut to about ``limit`` characters, for errors that echo input.

    Containers are shortened before they are printed whole, so a huge value costs no more
    than its first elements.
    """
    shorten = _Short()
    shorten.maxstring = shorten.maxlong = shorten.maxother = limit
    return clip(shorten.repr(value), limit)


def clip(text: str, limit: int = QUOTE_CHARS) -> str:
    """``text`` cut to ``limit`` characters (the cut marked with ``...``), on one line."""
    head = text[:limit + 1].replace("\r", " ").replace("\n", " ")
    return head if len(head) <= limit else f"{head[:limit - 3]}..."
