"""One-off studies: scripts that use the harness (matap.bench) and write only under
reports/ or out/; run as ``python -m matap.bench.studies.NAME``.

A study that resumes from its own rows keeps them in a :class:`matap.bench.store.ResultStore`
(locked, commit column, torn rows dropped) and starts its report with
:func:`matap.bench.header.report_header`; its ``__main__`` block calls :func:`run`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable


def run(main: Callable[[], int], prog: str) -> int:
    """Run a study's ``main`` as a command: bad input or a result file held by another run
    (:class:`~matap.errors.MatapInputError`) is one line on stderr and exit status 2; Ctrl-C is
    one line and 130. The rows stored before either stay."""
    from matap.errors import MatapInputError

    try:
        return main()
    except MatapInputError as e:
        sys.stderr.write(f"{prog}: {e}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted; the rows stored so far are kept\n")
        return 130
