"""FMI packaging: backend-neutral FMU definitions, pythonfmu/pythonfmu3 slaves, the builder.

``definition``, ``adapters``, ``loader``, ``core``, ``slave2`` and ``slave3`` run inside an
FMU (numpy only); ``xml`` and ``package`` are build-time only; ``reference`` writes the
reference results and ``host`` drives a built FMU with fmpy (tests, scripts).
"""
