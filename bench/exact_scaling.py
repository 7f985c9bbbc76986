"""Alias of ``python -m matap.bench.studies.exact_scaling`` (the command line the issues and notes cite)."""
from matap.bench.studies import run
from matap.bench.studies.exact_scaling import main

if __name__ == "__main__":
    raise SystemExit(run(main, "exact_scaling"))
