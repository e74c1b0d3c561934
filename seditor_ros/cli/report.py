"""seditor-report: write the documents' results tables from the result rows."""

from __future__ import annotations

import argparse

from seditor_ros.assessment.report import DOCUMENT_GLOBS, documents, regenerate, stale_tables
from seditor_ros.assessment.results import REPOSITORY


def report_main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="seditor-report",
        description="Regenerate every table marked <!-- seditor-report KIND ROWS --> in "
        f"{', '.join(DOCUMENT_GLOBS)} from the result rows it names (results/**/*.json, "
        "written by seditor-eval --record).",
    )
    parser.add_argument("--check", action="store_true",
                        help="change nothing; exit 1 naming each table that differs")
    args = parser.parse_args(argv)
    if args.check:
        stale = stale_tables()
        for table in stale:
            print(f"{table.document.relative_to(REPOSITORY)}: the table of {table.rows} differs "
                  "from its rows (run seditor-report)")
        raise SystemExit(1 if stale else 0)
    for document in documents():
        text = document.read_text()
        fresh = regenerate(text)
        if fresh != text:
            document.write_text(fresh)
            print(f"wrote {document.relative_to(REPOSITORY)}")
