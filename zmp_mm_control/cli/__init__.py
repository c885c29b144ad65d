"""argparse entry points behind scripts/."""
