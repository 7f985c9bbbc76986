"""Alias of ``python -m matap.bench.studies.external`` (the command line the issues and notes cite)."""
from matap.bench.studies import run
from matap.bench.studies.external import main

if __name__ == "__main__":
    raise SystemExit(run(main, "external"))
