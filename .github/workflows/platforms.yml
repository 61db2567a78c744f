# The README's test command, natively on the platforms this machine can only emulate or inspect: Windows (the
# binary runs under wine locally), Linux on ARM (under qemu-user locally) and macOS on Intel and on Apple silicon
# (checked by structure only locally). Each runner builds and tests its own platform's binary with rustup's
# toolchain: SEGWAY_PLATFORMS=host leaves out the cross builds and their emulated tests, which the x86_64 Linux job
# runs in full.
#
# Host mode holds pytest to tests/python/MIN_TESTS less the tests it skips, counted from pytest's own summary of
# skip reasons (tests/python/floor.py): it passes on this machine, and a vanished suite still fails it.
#
# This workflow has not run on hosted runners yet: it states what to run there, not a result.
name: platforms

on:
  push:
  pull_request:
  workflow_dispatch:

jobs:
  every-platform:
    name: x86_64 Linux, with every platform's binary (cross builds, wine, qemu-user, Mach-O checks)
    runs-on: ubuntu-24.04
    timeout-minutes: 90
    container: debian:12
    steps:
      - run: apt-get update && apt-get install -y --no-install-recommends git ca-certificates curl gcc libc6-dev
      - uses: actions/checkout@v4
      # The container's root does not own the checkout; git must still read it (the release bundle names its
      # commit, and the archives are dated by it).
      - run: git config --global --add safe.directory "$GITHUB_WORKSPACE"
      - run: curl -sSf https://sh.rustup.rs | sh -s -- -y --profile minimal
      - uses: actions/cache@v4
        with:
          path: ~/.cache/segway-fmu
          key: segway-fmu-cross-${{ hashFiles('Cargo.lock') }}
      - run: . "$HOME/.cargo/env" && bash .ci/run

  native:
    name: natively on ${{ matrix.name }}
    strategy:
      fail-fast: false
      matrix:
        include:
          - { name: Windows x86_64, os: windows-latest }
          - { name: macOS Intel, os: macos-13 }
          - { name: macOS Apple silicon, os: macos-14 }
          - { name: Linux ARM, os: ubuntu-24.04-arm }
    runs-on: ${{ matrix.os }}
    timeout-minutes: 90
    env:
      SEGWAY_PLATFORMS: host
    defaults:
      run:
        shell: bash
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - uses: dtolnay/rust-toolchain@stable
      - run: bash scripts/test.sh
