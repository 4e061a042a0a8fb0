"""``python -m evaluate.bench markdown FILE.json``: the Markdown tables of a result file."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from evaluate.bench.report import markdown

if __name__ == "__main__":  # python -m evaluate.bench markdown FILE.json
    if len(sys.argv) == 3 and sys.argv[1] == "markdown":
        print(markdown(json.loads(Path(sys.argv[2]).read_text())))
    else:
        print("usage: python -m evaluate.bench markdown RESULT.json "
              "(benchmarks run with: python -m evaluate bench ...)")
        sys.exit(2)
