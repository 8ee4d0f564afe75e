"""The ``covert-hunt`` command line.

Every sub-command takes ``--config FILE.yaml`` and repeatable ``--set section.key=value``
overrides; a bad key, type or value ends with one line on stderr naming it and exit code 2.
The sub-commands are in :mod:`covert_hunt.cli.commands`, their flags in :mod:`covert_hunt.cli.parser`.
"""

from __future__ import annotations

import os
import shlex
import sys

from covert_hunt.cli.parser import UsageError, build_parser
from covert_hunt.config import ConfigError
from covert_hunt.data.schema import DatasetError

__all__ = ["build_parser", "main"]


#: what an interrupted command leaves behind to resume from (the others write only when done)
_KEPT_ON_INTERRUPT = {
    "train": "the last checkpoint is kept",
    "train-evader": "the last checkpoint is kept",
    "reproduce": "finished stages and the last checkpoint of each training job are kept",
}


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except UsageError as exc:
        print(f"covert-hunt: error: {exc}", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except KeyboardInterrupt:
        again = "covert-hunt " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
        kept = _KEPT_ON_INTERRUPT.get(args.command)
        print(f"covert-hunt: interrupted; {kept + f'; rerun `{again}` to resume' if kept else 'nothing was written'}",
              file=sys.stderr)
        return 130
    except (ConfigError, DatasetError) as exc:
        print(f"covert-hunt: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`covert-hunt config | head`): nothing to report
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so the exit's flush is quiet too
        return 0
    except OSError as exc:
        print(f"covert-hunt: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "),
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

