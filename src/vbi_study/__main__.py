"""``python -m vbi_study``: the ``vbi-study`` command line."""

from .pipeline.cli import main

main(prog_name="vbi-study")
