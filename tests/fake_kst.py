"""The fake KST 1.7 server the KUKA client is tested against: :mod:`pipeline.sim.kst_server`.

It is written from the server's published source (its docstring cites the files and what each
contributes). It lives in the package, beside the other simulated parts of the cell, so that
``bench/kst_stop.py`` can measure against the same server the tests use; this module is the
tests' name for it.
"""

from pipeline.sim.kst_server import FakeKstServer, closed_port, fields, java_double, java_parse_double

__all__ = ["FakeKstServer", "closed_port", "fields", "java_double", "java_parse_double"]
