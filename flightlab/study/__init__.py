"""Studies: under which conditions a controller wins, and how many flights show it.

- :mod:`~flightlab.study.spec`: the study file (controllers, base campaign, factors, design, runs);
- :mod:`~flightlab.study.plan`: its cells and their keys;
- :mod:`~flightlab.study.run`: flying the pairs of every cell, resumable, into a Parquet dataset;
- :mod:`~flightlab.study.effects`: per-cell paired effects, Holm, simultaneous bands, crossover.

Shipped studies live in ``examples/``; docs/study.md describes the file and the statistics.
"""
