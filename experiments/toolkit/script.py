"""Entry point of an experiment script: bad input ends it with one line naming the problem."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path


def run_script(main: Callable[[], object]) -> None:
    """Call ``main()``; a ``ValueError`` (a ``ConfigError`` among them) or ``OSError`` exits with
    status 2 and ``<script>: error: <message>`` on stderr, an interrupt with status 130."""
    name = Path(sys.argv[0]).name
    try:
        main()
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        sys.exit(130)
    except (ValueError, OSError) as err:
        print(f"{name}: error: {' '.join(str(err).split())}", file=sys.stderr)
        sys.exit(2)


def config_arguments(usage_tail: str = "") -> tuple[str, list[str]]:
    """The command line's config path and what follows it (``key=value`` overrides, flags); with
    no config path the script exits with its usage line."""
    if len(sys.argv) < 2:
        sys.exit(f"usage: {sys.argv[0]} CONFIG [key=value ...]{' ' + usage_tail if usage_tail else ''}")
    return sys.argv[1], sys.argv[2:]
