"""Studies at scale of the Segway FMU's closed loop: parameter grids and Monte Carlo runs on Dask, each run through
the project's own FMI master in Rust (the native engine, by default) or through fmpy.

    python -m segway_study grid theta_i=0:0.61:36 t_hold=1:6:11 --out out/tilt-hold
    python -m segway_study montecarlo --samples 1000 --out out/rider
    python -m segway_study status out/rider

The modules: `spec` (the runs a study makes, checked before any starts), `runner` (one run through fmpy, the
per-worker files a study sends), `native` (the native engine: `segway-fmu runs` processes, one per worker
thread), `tasks` (what a study's batches share and the task a worker runs), `cluster` (Dask: batches, retries,
the window of batches in flight, the progress bar), `results` (runs.csv, the Parquet dataset, the tally of the
rows), `folder` (the study's folder: study.json, whether the study is whole, what an unfinished one has written
and how it is resumed), `plots` (the pictures), `report` (report.html), `cli` (the command line), `bench` (the
benchmark, with its plain C loop `plain_loop.c`).
"""
