"""Zip files so that the same files give the same bytes: entries sorted by name, one fixed timestamp, fixed
permissions, deflate at a fixed level, no extra fields. The bundle and the wheel are both written with it (the
.fmu and .ssp archives inside are the packer's, already reproducible). Byte-identity holds for one zlib
version: the deflate stream is zlib's."""

from __future__ import annotations

import os
import time
import zipfile
from pathlib import Path

#: The earliest time a zip entry can carry (its MS-DOS date starts in 1980).
ZIP_EPOCH = 315_532_800


def source_date_epoch() -> int:
    """SOURCE_DATE_EPOCH (the commit's time, which scripts/release.sh sets), or the zip epoch; refused when it
    is not a count of seconds."""
    text = os.environ.get("SOURCE_DATE_EPOCH")
    if text is None:
        return ZIP_EPOCH
    if not text.strip().isdigit():
        raise SystemExit(f"SOURCE_DATE_EPOCH={text!r} is not a count of seconds since 1970-01-01T00:00:00Z")
    return int(text)


def date_time(epoch: int) -> tuple[int, int, int, int, int, int]:
    """`epoch` as a zip entry's date and time (UTC; two-second resolution; no earlier than 1980)."""
    return time.gmtime(max(epoch, ZIP_EPOCH))[:6]


def write(zip_path: Path, entries: list[tuple[str, bytes]], epoch: int) -> None:
    """Write `entries` (name inside the zip, bytes) to `zip_path`, sorted by name, each a regular file of mode
    0644 stamped with `epoch`."""
    stamp = date_time(epoch)
    zip_path.parent.mkdir(parents=True, exist_ok=True)
    partial = zip_path.with_name(f".{zip_path.name}.partial")
    with zipfile.ZipFile(partial, "w") as archive:
        for name, data in sorted(entries, key=lambda e: e[0]):
            info = zipfile.ZipInfo(name, date_time=stamp)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # Unix, so that external_attr holds the permissions
            info.external_attr = (0o100644 << 16)
            archive.writestr(info, data, compress_type=zipfile.ZIP_DEFLATED, compresslevel=9)
    partial.replace(zip_path)


def tree_entries(root: Path, prefix: str = "") -> list[tuple[str, bytes]]:
    """Every file under `root` as (prefix + its path relative to root with '/' separators, bytes)."""
    return [(prefix + p.relative_to(root).as_posix(), p.read_bytes()) for p in sorted(root.rglob("*")) if p.is_file()]
