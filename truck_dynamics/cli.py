"""Command line (placeholder until the subcommands land)."""
import sys


def main(argv=None) -> int:
    print("truck-dynamics: no subcommands yet", file=sys.stderr)
    return 2
