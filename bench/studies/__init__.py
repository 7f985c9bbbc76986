"""One-off studies: scripts that use the harness (matap.bench) and write only under
reports/ or out/; run as ``python -m matap.bench.studies.NAME``."""
