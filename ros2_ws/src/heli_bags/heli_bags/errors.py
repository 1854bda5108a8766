"""The one error of the bag modules: a bag, a type or a path that cannot be used."""


class BagError(ValueError):
    """A bag that cannot be used; the message names the file and what is wrong (one line)."""


def one_line(exc):
    """An exception's message on one line (library messages often span several)."""
    return ' '.join(str(exc).split()) or type(exc).__name__
