#!/usr/bin/env bash
# The release bundle: every platform's binary built (scripts/platforms.sh, reusing its cache), every archive the
# pack step writes, both SSP files, the cross-check tree, LICENSE, CHANGELOG.md, a text for users, the Python
# wheel and SHA256SUMS, as segway-fmu-<version>.zip and the same tree unpacked (scripts/release/bundle.py).
#
#   bash scripts/release.sh                  a release, into target/release-bundle/
#   bash scripts/release.sh --out DIR        into DIR
#   bash scripts/release.sh --local          a local bundle: allowed from a dirty work tree or without every
#                                            platform, and named segway-fmu-<version>-local+<commit>[-dirty]
#
# A release refuses a dirty work tree (naming the files) and a missing platform (platforms.sh's pack step names
# it). Reproducible: SOURCE_DATE_EPOCH is the commit's time, which dates the descriptions and stamps every zip
# entry, so the same commit gives the same zip, byte for byte.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT=target/release-bundle
LOCAL=false
while [[ $# -gt 0 ]]; do
    case $1 in
        --out)
            [[ $# -ge 2 && -n $2 ]] || { echo "release.sh: --out needs a folder" >&2; exit 2; }
            OUT=$2; shift 2 ;;
        --local) LOCAL=true; shift ;;
        *) echo "release.sh: unknown argument '$1'; usage: bash scripts/release.sh [--out DIR] [--local]" >&2; exit 2 ;;
    esac
done

git rev-parse --git-dir >/dev/null 2>&1 || { echo "release.sh: not in a git work tree: a bundle names its commit" >&2; exit 2; }
dirty=$(git status --porcelain --untracked-files=normal)
if [[ -n $dirty && $LOCAL == false ]]; then
    echo "release.sh: refused: the work tree is dirty (commit or stash these, or pass --local):" >&2
    echo "$dirty" | sed 's/^/  /' >&2
    exit 1
fi

version=$(sed -n 's/^version = "\(.*\)"$/\1/p' Cargo.toml | head -n 1)
[[ -n $version ]] || { echo "release.sh: no version in Cargo.toml" >&2; exit 1; }
commit=$(git rev-parse --short=12 HEAD)
name=segway-fmu-$version
if [[ $LOCAL == true ]]; then
    name=$name-local+$commit
    [[ -z $dirty ]] || name=$name-dirty
fi
export SOURCE_DATE_EPOCH
SOURCE_DATE_EPOCH=$(git log -1 --format=%ct)

source scripts/prerequisites.sh
ensure_venv .venv test tests/python/requirements.txt python/requirements.txt

pack=$OUT/.pack-$name
rm -rf "$pack"
not_packed=""
if [[ $LOCAL == true ]]; then
    # Every platform when the toolchains are there; else what the cache holds, and the bundle says what it lacks.
    if ! bash scripts/platforms.sh --out "$pack"; then
        echo "release.sh: the cross builds failed; a local bundle of the binaries at hand" >&2
        rm -rf "$pack"
        not_packed=$(cargo run --release --quiet -- pack --out "$pack" | sed -n 's/^not packed: //p')
    fi
else
    bash scripts/platforms.sh --out "$pack"
fi

.venv/bin/python scripts/release/bundle.py --pack "$pack" --out "$OUT" --name "$name" --version "$version" \
    --not-packed "$not_packed"
rm -rf "$pack"
.venv/bin/twine check --strict "$OUT/$name/segway_fmu-$version-py3-none-any.whl"
(cd "$OUT/$name" && sha256sum -c --quiet SHA256SUMS)
echo "bundle: $OUT/$name.zip ($(du -k "$OUT/$name.zip" | cut -f1) KiB), sha256 $(sha256sum "$OUT/$name.zip" | cut -d' ' -f1)"
