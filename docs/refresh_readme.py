"""Refresh the generated blocks of README.md.

    python docs/refresh_readme.py          # the headline table, from docs/table_*.md
    python docs/refresh_readme.py --demo   # also the demo transcript: runs `wag demo` (seconds
                                           # once its runs exist, minutes on a fresh clone)

The headline block is what ``wag figures --publish docs`` writes too
(:func:`wag.figures.headline.refresh_readme`); tests/test_readme.py fails when it is stale.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from wag.figures.headline import block, refresh_readme, replace_block
from wag.io import write_text
from wag.paths import data_root

ROOT = Path(__file__).resolve().parent.parent


def demo_transcript() -> str:
    """What `wag demo` prints on stdout as a user first sees it, as a fenced text block: run in an
    empty folder of its own (so its table holds the demo's runs only, not this checkout's
    runs/), with this checkout's data root and its caches (warm once any demo has run here)."""
    env = {**os.environ, "WAG_DATA": str(data_root().resolve())}
    with tempfile.TemporaryDirectory(prefix="wag-demo-") as tmp:
        out = subprocess.run(
            [sys.executable, "-m", "wag", "demo", "--quiet"],
            cwd=tmp,
            env=env,
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    lines = [ln.rstrip() for ln in out.strip("\n").splitlines()]
    return "```text\n" + "\n".join(lines) + "\n```\n"


def refresh_demo(readme: Path) -> bool:
    """Rewrite the ``demo`` block of ``readme``; return whether it changed."""
    text = readme.read_text(encoding="utf-8")
    if block(text, "demo") is None:
        raise SystemExit(f"{readme} has no <!-- generated: demo --> block")
    new = replace_block(text, "demo", demo_transcript())
    if new == text:
        return False
    write_text(readme, new)
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--readme", type=Path, default=ROOT / "README.md")
    parser.add_argument("--docs", type=Path, default=ROOT / "docs")
    parser.add_argument("--demo", action="store_true", help="also rerun `wag demo` and paste it")
    args = parser.parse_args(argv)
    changed = refresh_readme(args.readme, args.docs)
    print(f"headline: {'updated' if changed else 'up to date'}")
    if args.demo:
        print(f"demo: {'updated' if refresh_demo(args.readme) else 'up to date'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
