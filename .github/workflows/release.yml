# The release of a version tag: the bundle built once on x86_64 Linux (every platform's binary cross-built, as the
# test command does), then unpacked and tested natively as a user meets it on Windows, macOS (Intel and Apple
# silicon), Linux ARM and x86_64 Linux, each with fmpy and the rest from PyPI only
# (tests/bundle/check_bundle.py), and, when every platform passed, the zip and its SHA256SUMS attached to the
# tag's GitHub release.
#
# This workflow has not run on hosted runners yet: it states what to run there, not a result. The test it runs on
# each platform has run here, on x86_64 Linux.
name: release

on:
  push:
    tags: ["v*"]
  workflow_dispatch:

permissions:
  contents: write

jobs:
  bundle:
    name: the bundle, built on x86_64 Linux
    runs-on: ubuntu-24.04
    timeout-minutes: 90
    container: debian:12
    steps:
      - run: apt-get update && apt-get install -y --no-install-recommends git ca-certificates curl gcc libc6-dev
      - uses: actions/checkout@v4
      # The container's root does not own the checkout; git must still read it (the bundle names its commit).
      - run: git config --global --add safe.directory "$GITHUB_WORKSPACE"
      - run: curl -sSf https://sh.rustup.rs | sh -s -- -y --profile minimal
      - uses: actions/cache@v4
        with:
          path: ~/.cache/segway-fmu
          key: segway-fmu-cross-${{ hashFiles('Cargo.lock') }}
      - run: . "$HOME/.cargo/env" && bash scripts/release.sh --out dist
      - uses: actions/upload-artifact@v4
        with:
          name: bundle
          path: |
            dist/segway-fmu-*.zip
            dist/segway-fmu-*/SHA256SUMS
          if-no-files-found: error

  test:
    name: the bundle tested natively on ${{ matrix.name }}
    needs: bundle
    strategy:
      fail-fast: false
      matrix:
        include:
          - { name: Windows x86_64, os: windows-latest }
          - { name: macOS Intel, os: macos-13 }
          - { name: macOS Apple silicon, os: macos-14 }
          - { name: Linux ARM, os: ubuntu-24.04-arm }
          - { name: x86_64 Linux, os: ubuntu-24.04 }
    runs-on: ${{ matrix.os }}
    timeout-minutes: 30
    defaults:
      run:
        shell: bash
    steps:
      # The checkout gives the bundle test and the pins of fmpy and numpy; nothing of it is installed.
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - uses: actions/download-artifact@v4
        with:
          name: bundle
          path: dist
      - run: python tests/bundle/check_bundle.py dist/segway-fmu-*.zip --pins tests/python/requirements.txt python/requirements.txt

  publish:
    name: attach the zip and SHA256SUMS to the release
    needs: test
    runs-on: ubuntu-24.04
    steps:
      - uses: actions/download-artifact@v4
        with:
          name: bundle
          path: dist
      - run: gh release create "$GITHUB_REF_NAME" dist/segway-fmu-*.zip dist/segway-fmu-*/SHA256SUMS --repo "$GITHUB_REPOSITORY" --title "$GITHUB_REF_NAME" --notes-file dist/segway-fmu-*/SHA256SUMS
        env:
          GH_TOKEN: ${{ github.token }}
