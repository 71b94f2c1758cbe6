"""The benchmarks of snntd3_jax: stage scripts, their registry and the pages they render.

Each stage script (``python benchmarks/NAME.py --help``) measures one thing and writes its
figures as JSON; ``benchmarks/stages.py`` registers every stage (how ``run_all.py`` runs it,
the file it writes, how that file renders and the headline figures it gives), and
``python benchmarks/run_all.py`` runs stages and renders ``benchmarks/RESULTS.md`` and the
pages under ``benchmarks/pages/`` from ``benchmarks/results/*.json``.

The scripts import each other as ``benchmarks.NAME``, so the repository root must be
importable: ``pip install -e .`` (the package list includes ``benchmarks``) or
``PYTHONPATH=.`` from the checkout.
"""
