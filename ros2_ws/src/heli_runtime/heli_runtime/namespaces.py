"""The rule a vehicle's namespace follows, and its check (no ROS import): the one source the launch file,
heli_launch, the live view's layout and the tests share."""

import re

# rmw refuses longer namespaces at 246 characters; the stack's longest names add up to ~60 after it.
NAMESPACE_MAX_LENGTH = 200
NAMESPACE_RULE = ("a namespace is one or more names joined by '/' (an optional leading '/'), each made of ASCII "
                  "letters, digits and '_' and not starting with a digit, e.g. veh1 or /fleet/veh_2; no "
                  f"empty name ('//'), no trailing '/', at most {NAMESPACE_MAX_LENGTH} characters")
_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*\Z')
_CHARACTERS = re.compile(r'[A-Za-z0-9_/]*\Z')


def check_namespace(text, what='namespace'):
    """The absolute form of namespace `text` ('' and '/': the root namespace, returned as ''), or ValueError
    with one line naming `what`, the value, what is wrong and the rule."""
    if text in ('', '/'):
        return ''
    absolute = text if text.startswith('/') else '/' + text
    problem = None
    if not _CHARACTERS.match(text):
        bad = next((c for c in text if not _CHARACTERS.match(c)), '')
        problem = f'the character {bad!r} is not allowed'
    elif absolute.endswith('/'):
        problem = "it ends with '/'"
    elif '//' in absolute:
        problem = "it holds an empty name ('//')"
    elif len(absolute) > NAMESPACE_MAX_LENGTH:
        problem = f'{len(absolute)} characters'
    else:
        bad = next((name for name in absolute[1:].split('/') if not _NAME.match(name)), None)
        if bad is not None:
            problem = f'the name {bad!r} starts with a digit'
    if problem:
        raise ValueError(f'{what} {text!r}: {problem}; {NAMESPACE_RULE}')
    return absolute
