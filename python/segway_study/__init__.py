"""Studies at scale of the Segway FMU's closed loop: parameter grids and Monte Carlo runs through fmpy, on Dask.

    python -m segway_study grid theta_i=0:0.61:36 t_hold=1:6:11 --out out/tilt-hold
    python -m segway_study montecarlo --samples 1000 --out out/rider

The modules: `spec` (the runs a study makes, checked before any starts), `runner` (one run through fmpy, the
per-worker FMU cache and the task a worker runs), `cluster` (Dask: batches, retries, the progress bar),
`results` (runs.csv, study.json), `plots` (the pictures), `cli` (the command line), `bench` (the benchmark).
"""
