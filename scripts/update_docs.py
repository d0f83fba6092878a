#!/usr/bin/env python3
"""Regenerates the printed output the docs show after their Python examples
(docs/python.md's worked example) from what they print now, then runs every
documented example as Docs.ExamplesRun does; read the diff before committing.

  scripts/update_docs.py [--exe build/jointkin] [DOC...]
"""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "docs"))
import run_examples  # noqa: E402

if __name__ == "__main__":
    sys.argv.insert(1, "--update")
    sys.exit(run_examples.main())
