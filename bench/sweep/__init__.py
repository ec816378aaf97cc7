"""The sweep engine: a config becomes a plan, the plan runs, every cell becomes a CSV row.

- ``config``: the YAML schema, its validation, the key and seed derivation;
- ``runner``: the plan (groups of cells sharing one embedding) and what one group does: embed
  (``calibrate`` searches the strength), attack, extract, measure;
- ``driver``: the one sweep driver, every group through the cell store on an engine;
- ``executors``: the engines (this process, a local process pool, Dask);
- ``store``: finished cells on disk (resume), the output lock;
- ``results``: the CSV columns (the one place they are defined), the one writer of files
  (atomic), records and the manifest.

It imports ``bench.metrics``, ``attacks`` and ``watermark``, never ``bench.report`` or above.
"""
