"""One module per `rigloop` subcommand: argparse, printing and exit codes only; the
work is done by the library subpackages. `rigloop.cli` builds the parser from these
modules."""
