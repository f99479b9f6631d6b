"""``python -m studies.hyperparams ALGO``: print the installed hyperparameter YAML of ALGO."""

from __future__ import annotations

import sys

from studies.hyperparams import FILES, conf_file


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or args[0] not in FILES:
        print(f"usage: python -m studies.hyperparams {{{','.join(sorted(FILES))}}}", file=sys.stderr)
        return 2
    print(conf_file(args[0]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
