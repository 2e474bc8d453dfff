"""The command line's module docstring lists every option argparse accepts, per command (the
docstring is the CLI's twin table; a flag added to argparse and not to it fails here)."""

import re

from jaxslosh import cli


def test_docstring_lists_every_option():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, command in sub.choices.items():
        flags = {o for a in command._actions for o in a.option_strings
                 if o.startswith("--") and o != "--help"}
        blocks = re.findall(rf"    jaxslosh {name}\b[^\n]*(?:\n {{19,}}[^\n]*)*", cli.__doc__)
        assert blocks, name
        listed = set(re.findall(r"--[a-z][a-z-]*", " ".join(blocks)))
        assert flags <= listed, (name, sorted(flags - listed))
        assert listed <= flags, (name, sorted(listed - flags))
