"""``python -m ccil_rl.diagnose KIND [options]``: run one diagnostic; ``--help`` lists the kinds, ``KIND --help``
its options."""
from __future__ import annotations

import argparse
import sys

from ccil_rl.diagnose import KINDS, kind_module

PROG = "python -m ccil_rl.diagnose"


def summary(kind: str) -> str:
    """The kind's one-line summary: the first line of its module's docstring."""
    return kind_module(kind).__doc__.splitlines()[0]


def usage() -> str:
    """The command's help: how to call it and one line per kind."""
    width = max(map(len, KINDS))
    return "\n".join([f"usage: {PROG} KIND [options]   ({PROG} KIND --help: the kind's options)", "", "kinds:",
                      *(f"  {kind:<{width}}  {summary(kind)}" for kind in KINDS)])


def main(argv: list[str] | None = None) -> int:
    """Run the kind ``argv`` names with the rest of ``argv`` as its options; 2 without a known kind (an unknown one
    is a one-line error naming the known ones)."""
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print(usage(), file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    kind, options = argv[0], argv[1:]
    if kind not in KINDS:
        print(f"error: unknown kind {kind!r}; the kinds are {', '.join(KINDS)}", file=sys.stderr)
        return 2
    parser = argparse.ArgumentParser(prog=f"{PROG} {kind}", description=summary(kind))
    module = kind_module(kind)
    module.add_arguments(parser)
    module.main(parser.parse_args(options))
    return 0


if __name__ == "__main__":
    sys.exit(main())
