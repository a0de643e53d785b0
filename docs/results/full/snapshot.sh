#!/usr/bin/env bash
# Compress every result store under docs/results/full into <store>.xz for committing, from a
# consistent copy (sqlite3 .backup), so it is safe while a stage is still writing the store.
# Usage: bash docs/results/full/snapshot.sh     (then git add the .xz files)
set -euo pipefail
cd "$(dirname "$0")"
find . -name '*.sqlite' -type f | sort | while read -r db; do
    tmp="$(mktemp "${db}.copy.XXXXXX")"
    sqlite3 "$db" ".backup '$tmp'"
    n="$(sqlite3 "$tmp" 'select count(*) from runs')"   # what the .xz holds, not the live store
    xz -9 -T1 -c "$tmp" > "$db.xz.part" && mv "$db.xz.part" "$db.xz"
    rm -f "$tmp"
    echo "$db.xz: $n runs, $(du -h "$db.xz" | cut -f1)"
done
