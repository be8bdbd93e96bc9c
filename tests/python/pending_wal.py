#!/usr/bin/env python3
"""Copy a rosbag2 `.db3` as a recorder stopped before a checkpoint leaves it.

Usage: pending_wal.py SRC_DB3 OUT_DB3 N

Writes OUT_DB3 in WAL journal mode with its last N messages (by row id)
committed to the write-ahead log `OUT_DB3-wal` only: they are taken out of a
copy of SRC_DB3, written back through a WAL-mode connection that never
checkpoints, and the file and its log copied while that connection is still
open (closing it would checkpoint the log into the file and remove it).
SRC_DB3 is not changed. Prints one JSON object on stdout:
  moved          N
  rows_in_file   the rows OUT_DB3 holds read alone (immutable, its log ignored)
  rows           the rows OUT_DB3 holds with its log
  wal_bytes      the size of OUT_DB3-wal
"""

import json
import shutil
import sqlite3
import sys
import tempfile
from pathlib import Path


def rows(db, immutable):
    uri = f"file:{db}?{'immutable=1' if immutable else 'mode=ro'}"
    with sqlite3.connect(uri, uri=True) as conn:
        return conn.execute("SELECT count(*) FROM messages").fetchone()[0]


def main(src, out, n):
    src, out = Path(src), Path(out)
    wal = Path(f"{out}-wal")
    with tempfile.TemporaryDirectory() as live_dir:
        live = Path(live_dir) / out.name
        shutil.copyfile(src, live)
        conn = sqlite3.connect(live, isolation_level=None)
        last = conn.execute(
            "SELECT id, topic_id, timestamp, data FROM messages ORDER BY id DESC LIMIT ?",
            (n,),
        ).fetchall()
        conn.execute("DELETE FROM messages WHERE id >= ?", (last[-1][0],))
        conn.execute("PRAGMA journal_mode = WAL")
        conn.execute("PRAGMA wal_autocheckpoint = 0")
        conn.execute("BEGIN")
        conn.executemany("INSERT INTO messages VALUES (?, ?, ?, ?)", reversed(last))
        conn.execute("COMMIT")
        shutil.copyfile(live, out)
        shutil.copyfile(Path(f"{live}-wal"), wal)
        conn.close()
    # Counted from a copy: even a read-only connection of a WAL-mode file
    # writes a -shm beside it.
    with tempfile.TemporaryDirectory() as look_dir:
        look = Path(look_dir) / out.name
        shutil.copyfile(out, look)
        in_file = rows(look, immutable=True)
        shutil.copyfile(wal, Path(f"{look}-wal"))
        with_log = rows(look, immutable=False)
    print(
        json.dumps(
            {
                "moved": len(last),
                "rows_in_file": in_file,
                "rows": with_log,
                "wal_bytes": wal.stat().st_size,
            }
        )
    )


if __name__ == "__main__":
    if len(sys.argv) != 4:
        print("usage: pending_wal.py SRC_DB3 OUT_DB3 N", file=sys.stderr)
        sys.exit(1)
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]))
