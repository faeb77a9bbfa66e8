"""Benchmarks that ship with the library: ``python -m fusion.benchmark <command>``.

Commands: ``strapdown`` (speed of P and of the mechanization), and the others listed by
``python -m fusion.benchmark --help``. Each prints a table and, with ``--out``, writes it
as JSON beside the machine description.
"""
