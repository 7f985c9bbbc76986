"""Alias of ``python -m matap.bench.studies.bench_rules`` (the command line the issues and notes cite)."""
from matap.bench.studies.bench_rules import main

if __name__ == "__main__":
    raise SystemExit(main())
