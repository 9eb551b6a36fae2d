"""Write the shipped generic vessel RAO table from its stated method (platform_motion.hull_rao).

  .venv/bin/python tools/make_rao_table.py        rewrites platform_motion/data/osv-80m.csv
tests/test_vessel.py checks that the shipped file still matches what this writes.
"""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from platform_motion.hull_rao import OSV_80M_COMMENTS, osv_80m_table  # noqa: E402
from platform_motion.vessel import DATA_DIR, format_rao_csv  # noqa: E402


def main() -> int:
    path = DATA_DIR / "osv-80m.csv"
    path.write_text(format_rao_csv(osv_80m_table(), OSV_80M_COMMENTS), encoding="utf-8")
    print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
